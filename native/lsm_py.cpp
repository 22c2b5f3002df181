// Python bindings of the LSM simulator (lsmarm._kernel.lsm_*). The Python-facing API with full
// argument checking is lsmarm.backends.native; these functions re-check shapes, dtypes, sizes and
// ranges so that a direct caller also gets an exception rather than undefined behaviour: every size is
// checked against the others and against overflow (lsm::checked_mul) before anything is allocated,
// every value is finite and within lsm::VALUE_MAX, a config must fit the model it starts a trial of,
// None is refused where an object is expected. A trial whose state or output turns NaN or infinite
// stops with lsmarm._kernel.NonFiniteError (ValueError, FloatingPointError) naming the trial of a batch,
// the liquid, the value and the first step (found by replaying the trial with every step checked: the
// fast loops check every lsm::CHECK_EVERY steps). One LsmTrial serves one thread (native/guard.hpp).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "guard.hpp"
#include "lsm.hpp"
#include "loop_py.hpp"

namespace py = pybind11;

namespace {

template <class T>
using Arr = py::array_t<T, py::array::c_style | py::array::forcecast>;
using I64 = py::array_t<int64_t, py::array::c_style>;

using lsm::shape_str;

std::string num(double x) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", x);
    return buf;
}

void need_1d(const py::array &a, py::ssize_t n, const char *name) {
    if (a.ndim() != 1 || a.shape(0) != n)
        throw py::value_error(std::string(name) + " must be shaped (" + std::to_string(n) + ",), got " + shape_str(a));
}

// every value finite and |x| <= lsm::VALUE_MAX
void need_finite(const double *p, py::ssize_t n, const char *name) {
    for (py::ssize_t i = 0; i < n; ++i) {
        if (!std::isfinite(p[i])) throw py::value_error(std::string(name) + " contains NaN or infinity");
        if (std::fabs(p[i]) > lsm::VALUE_MAX)
            throw py::value_error(std::string(name) + " contains " + num(p[i]) + ", out of range; allowed [-" +
                                  num(lsm::VALUE_MAX) + ", " + num(lsm::VALUE_MAX) + "]");
    }
}

double need_value(double x, const char *name, double lo = -lsm::VALUE_MAX, double hi = lsm::VALUE_MAX) {
    if (!(std::isfinite(x) && x >= lo && x <= hi))
        throw py::value_error(std::string(name) + "=" + num(x) + " is out of range; allowed [" + num(lo) + ", " + num(hi) + "]");
    return x;
}

std::vector<double> vec_f(const Arr<double> &a, py::ssize_t n, const char *name) {
    need_1d(a, n, name);
    need_finite(a.data(), n, name);
    return std::vector<double>(a.data(), a.data() + n);
}

int need_threads(int threads) {
    if (threads < 1 || threads > lsm::MAX_THREADS)
        throw py::value_error("threads=" + std::to_string(threads) + " is out of range; allowed [1, " +
                              std::to_string(lsm::MAX_THREADS) + "]");
    return threads;
}

template <class P>
const P &need_obj(const P &p, const std::string &name, const char *type) {
    if (!p) throw py::value_error(name + " must be an " + type + ", got None");
    return p;
}

struct LsmConfig : lsm::TrialConfig {
    py::object keep_noise, keep_resets;
};

using ModelPtr = std::shared_ptr<lsm::Model>;
using ConfigPtr = std::shared_ptr<LsmConfig>;

// A trial stepped or run from Python. Its state is checked every CHECK_EVERY steps (and at the end of
// every run); the inputs of every step since the reset are kept, so that a finding is traced to its first
// step by replaying the trial from its reset with every step checked. Past HIST_MAX inputs (a trial of
// 4 million steps of a 4-group code) the history is dropped and the trial checks every step instead.
constexpr size_t HIST_MAX = size_t(1) << 24;

struct PyTrial {
    ModelPtr model;
    ConfigPtr cfg;  // keeps the noise / reset arrays alive
    lsm::Trial trial;
    bool ready = false;
    lsm::ThreadGuard guard;
    std::vector<int64_t> hist;  // the inputs of every step since the reset (hist_ok)
    int64_t hist_steps = 0;
    bool hist_ok = true;
    size_t hist_max = HIST_MAX;
    int64_t since = 0;  // steps since the last state check

    void start() {
        hist.clear();
        hist_steps = 0;
        hist_ok = true;
        since = 0;
    }
    // the state checked; on a finding the first non-finite step, from the history (ready cleared)
    void check() {
        try {
            trial.check_state();
        } catch (lsm::NonFinite &) {
            ready = false;
            if (hist_ok) replay();
            throw;
        }
    }
    // the whole trial again from its reset, every step checked: throws the first NonFinite
    void replay() {
        lsm::Trial fresh;
        fresh.reset(*model, *cfg);
        fresh.replay_checked(hist.data(), hist_steps);
    }
    // room for `steps` more steps of inputs, else (the unchecked steps checked first) no history any more
    bool record(const int64_t *act, int64_t steps) {
        if (!hist_ok) return false;
        const size_t add = (size_t)steps * (size_t)model->G;
        if (hist.size() + add > hist_max) {
            check();
            hist_ok = false;
            std::vector<int64_t>().swap(hist);
            return false;
        }
        hist.insert(hist.end(), act, act + add);
        hist_steps += steps;
        return true;
    }
};

const char *const TRIAL = "this LsmTrial (a NativeBackend's simulator)";

ConfigPtr make_config(const ModelPtr &m, const Arr<double> &v_init, const Arr<double> &i_offset, const Arr<double> &v_reset,
                      uint64_t seed, double sigma, py::object noise, py::object resets, py::object synapse_alive,
                      py::object neuron_alive) {
    need_obj(m, "model", "LsmModel");
    auto c = std::make_shared<LsmConfig>();
    const py::ssize_t n = m->n;
    c->v_init = vec_f(v_init, n, "v_init");
    c->i_offset = vec_f(i_offset, n, "i_offset");
    c->v_reset = vec_f(v_reset, n, "v_reset");
    c->seed = seed;
    if (!(std::isfinite(sigma) && sigma >= 0 && sigma <= lsm::VALUE_MAX))
        throw py::value_error("noise_sigma=" + num(sigma) + " is out of range; allowed [0, " + num(lsm::VALUE_MAX) + "] nA");
    c->sigma = sigma;
    auto rows = [&](py::object obj, const char *name, const double *&ptr, int64_t &nrows, int64_t &ncols, py::object &keep) {
        if (obj.is_none()) return;
        Arr<double> a = Arr<double>::ensure(obj);
        if (!a) throw py::value_error(std::string(name) + " must be a float array");
        if (a.ndim() != 2 || a.shape(1) != n || a.shape(0) < 1)
            throw py::value_error(std::string(name) + " must be shaped (steps >= 1, " + std::to_string(n) + "), got " + shape_str(a));
        need_finite(a.data(), a.size(), name);
        keep = a;
        ptr = a.data();
        nrows = a.shape(0);
        ncols = a.shape(1);
    };
    rows(noise, "noise", c->noise, c->noise_rows, c->noise_cols, c->keep_noise);
    rows(resets, "reset_values", c->resets, c->reset_rows, c->reset_cols, c->keep_resets);
    auto mask = [&](py::object obj, py::ssize_t len, const char *name, std::vector<uint8_t> &out) {
        if (obj.is_none()) return;
        Arr<bool> a = Arr<bool>::ensure(obj);
        if (!a) throw py::value_error(std::string(name) + " must be a bool array");
        need_1d(a, len, name);
        out.assign(a.data(), a.data() + len);
    };
    mask(synapse_alive, m->n_syn, "synapse_alive", c->synapse_alive);
    mask(neuron_alive, n, "neuron_alive", c->neuron_alive);
    return c;
}

// cfg fits md (lsm::check_config as a ValueError naming the argument)
void fit_config(const lsm::Model &md, const LsmConfig &cfg, const std::string &name) {
    try {
        lsm::check_config(md, cfg);
    } catch (const std::invalid_argument &e) {
        throw py::value_error(name + ": " + e.what());
    }
}

void check_active(const int64_t *a, py::ssize_t count, const lsm::Model &m) {
    for (py::ssize_t i = 0; i < count; ++i)
        if (a[i] < -1 || a[i] >= m.n_inputs)
            throw py::value_error("active index " + std::to_string(a[i]) + " is out of range; allowed [-1, " +
                                  std::to_string(m.n_inputs - 1) + "] (-1 = silent)");
}

I64 as_active(py::object obj, py::ssize_t G, const char *name) {
    I64 a = I64::ensure(obj);
    if (!a) throw py::value_error(std::string(name) + " must be an integer array");
    if (a.ndim() != 2 || a.shape(1) != G)
        throw py::value_error(std::string(name) + " must be shaped (steps, " + std::to_string(G) + "), got " + shape_str(a));
    return a;
}

// run T steps of an open-loop trial; outputs may be null. The state is checked every CHECK_EVERY steps
// and after the last (NonFinite; the streaming stores are fenced either way)
void run_open(lsm::Trial &tr, const int64_t *act, int64_t T, bool *spk, double *vout, double *filt) {
    const int64_t n = tr.M->n, G = tr.M->G;
    tr.noise_block = 1;  // see Trial::noise_block
    int64_t since = 0;
    try {
        for (int64_t t = 0; t < T; ++t) {
            tr.advance(act + t * G, filt ? filt + t * n : nullptr, spk ? spk + t * n : nullptr);
            if (vout) std::copy(tr.v.begin(), tr.v.begin() + n, vout + t * n);
            if (__builtin_expect(++since == lsm::CHECK_EVERY || t + 1 == T, 0)) {
                since = 0;
                tr.check_state();
            }
        }
    } catch (...) {
        lsm::store_fence();
        throw;
    }
    lsm::store_fence();  // the filt rows' streaming stores, before the caller or another thread reads them
}

// run_open, and when it finds a non-finite state the first step of it: `start` replays the run's
// steps with every step checked (a snapshot of the state the run started from, or a fresh reset)
template <class Start>
void run_open_checked(lsm::Trial &tr, const int64_t *act, int64_t T, bool *spk, double *vout, double *filt, Start start) {
    try {
        run_open(tr, act, T, spk, vout, filt);
    } catch (lsm::NonFinite &) {
        lsm::Trial again = start();
        again.noise_block = 1;
        again.replay_checked(act, T);
        throw;  // not found again (cannot happen: the trial is deterministic): the periodic check's finding
    }
}

// a (a, b) bool array for spike rasters: not cleared, every row is written (Trial::spike_row)
py::array_t<bool> bool_rows(py::ssize_t a, py::ssize_t b) { return py::array_t<bool>({a, b}); }

// a C-contiguous (a, b) float64 array starting on a 64-byte boundary (a view into a buffer 8 doubles
// longer): rows of a multiple of 8 doubles are then all aligned, and the bee loop writes the filtered
// states with streaming stores
py::array_t<double> aligned_rows(py::ssize_t a, py::ssize_t b) {
    py::array_t<double> buf(a * b + 8);
    const uintptr_t p = (uintptr_t)buf.data();
    const py::ssize_t off = (p & 7) ? 0 : (py::ssize_t)(((64 - (p & 63)) & 63) / 8);
    return py::array_t<double>({a, b}, {b * (py::ssize_t)sizeof(double), (py::ssize_t)sizeof(double)},
                               buf.mutable_data() + off, buf);
}

// the number of elements of an output array, refused before allocating when it overflows
constexpr int64_t MAX_ELEMENTS = int64_t(1) << 50;
int64_t elements(std::initializer_list<int64_t> dims, const char *what) {
    __int128 e = 1;
    std::string shown;
    for (int64_t d : dims) {
        if (d < 0) throw py::value_error(std::string(what) + " must be >= 0");
        e = std::min<__int128>(e * d, (__int128)1 << 100);  // saturating: every factor is below 2**63
        shown += (shown.empty() ? "" : " x ") + std::to_string(d);
    }
    if (e > MAX_ELEMENTS)
        throw py::value_error(std::string(what) + " = " + shown + " is out of range; allowed at most " +
                              std::to_string(MAX_ELEMENTS) + " elements");
    return (int64_t)e;
}

PyObject *g_nonfinite = nullptr;  // lsmarm._kernel.NonFiniteError

}  // namespace

namespace lsm {

ClosedLoop closed_loop_of(int mode, const py::array_t<double, py::array::c_style | py::array::forcecast> &grid,
                          const std::vector<py::array_t<double, py::array::c_style | py::array::forcecast>> &coefs,
                          const py::array_t<double, py::array::c_style | py::array::forcecast> &intercepts,
                          const py::array_t<double, py::array::c_style | py::array::forcecast> &bias,
                          const py::array_t<double, py::array::c_style | py::array::forcecast> &range,
                          const py::array_t<double, py::array::c_style | py::array::forcecast> &start, int64_t steps,
                          const py::array_t<bool, py::array::c_style | py::array::forcecast> &alive,
                          const std::vector<LoopShape> &liquids) {
    ClosedLoop cl;
    const int L = (int)liquids.size();
    if (L < 1) throw py::value_error("closed loop needs at least one liquid");
    if (mode < 0 || mode > 3) throw py::value_error("mode code must be 0..3");
    if (mode == SINGLE && L != 1) throw py::value_error("mode 'single' needs exactly one liquid, got " + std::to_string(L));
    cl.mode = mode;
    cl.L = L;
    if (grid.ndim() != 2) throw py::value_error("grid must be shaped (J, M)");
    if (grid.shape(0) > (1 << 20)) throw py::value_error("grid has " + std::to_string(grid.shape(0)) + " groups; allowed at most 2**20");
    const int J = (int)grid.shape(0);
    cl.J = J;
    cl.M = grid.shape(1);
    if (J > 0 && cl.M < 1) throw py::value_error("grid must have at least one point per group, got shape " + shape_str(grid));
    cl.steps = steps;
    if (steps < 1 || steps > (int64_t(1) << 40))
        throw py::value_error("steps=" + std::to_string(steps) + " is out of range; allowed [1, 2**40]");
    cl.grid.assign(grid.data(), grid.data() + grid.size());
    need_finite(cl.grid.data(), grid.size(), "grid");
    cl.grid_sorted = true;
    for (int j = 0; j < J; ++j)
        for (int64_t i = 1; i < cl.M; ++i)
            if (!(cl.grid[j * cl.M + i - 1] <= cl.grid[j * cl.M + i])) cl.grid_sorted = false;
    const bool mono = mode == MONOLITHIC;
    const int nR = mono ? 1 : L;
    if ((int)coefs.size() != nR) throw py::value_error("expected " + std::to_string(nR) + " readout coefficient arrays, got " + std::to_string(coefs.size()));
    int64_t ntot = 0;
    for (const LoopShape &md : liquids) {
        if (md.G != J) throw py::value_error("every liquid's code must have J = " + std::to_string(J) + " groups");
        if (md.n_inputs != J * cl.M) throw py::value_error("the code's inputs must be J x M");
        ntot += md.n;
    }
    for (int r = 0; r < nR; ++r) {
        const int64_t nr = mono ? ntot : liquids[r].n;
        const auto &C = coefs[r];
        if (C.ndim() != 2 || C.shape(0) != J || C.shape(1) != nr)
            throw py::value_error("readout " + std::to_string(r) + " coef must be shaped (" + std::to_string(J) + ", " + std::to_string(nr) + "), got " + shape_str(C));
        need_finite(C.data(), C.size(), "coef");
        cl.coef.emplace_back(C.data(), C.data() + C.size());
    }
    cl.n_total = ntot;
    if (intercepts.ndim() != 2 || intercepts.shape(0) != nR || intercepts.shape(1) != J)
        throw py::value_error("intercepts must be shaped (" + std::to_string(nR) + ", " + std::to_string(J) + ")");
    cl.intercept.assign(intercepts.data(), intercepts.data() + intercepts.size());
    need_finite(cl.intercept.data(), intercepts.size(), "intercept");
    cl.bias = vec_f(bias, J, "bias");
    cl.range = vec_f(range, J, "range");
    cl.start = vec_f(start, J, "start");
    need_1d(alive, L, "column_alive");
    cl.alive.assign(alive.data(), alive.data() + L);
    int na = 0;
    for (auto a : cl.alive) na += a ? 1 : 0;
    if (na == 0) throw py::value_error("column_alive kills every liquid");
    return cl;
}

}  // namespace lsm

void register_lsm(py::module_ &m) {
    // lsmarm._kernel.NonFiniteError: a ValueError and a FloatingPointError, with the fields of lsm::NonFinite
    {
        PyObject *bases = PyTuple_Pack(2, PyExc_ValueError, PyExc_FloatingPointError);
        g_nonfinite = PyErr_NewExceptionWithDoc(
            "lsmarm._kernel.NonFiniteError",
            "A trial's state or output became NaN or infinite. Attributes: trial (index in the batch or None), "
            "liquid (or None), step (the first step with the value, 0-based), quantity ('v', 'ie', 'ii', "
            "'output', 'command'), index (neuron or output), value.",
            bases, nullptr);
        Py_DECREF(bases);
        if (!g_nonfinite) throw py::error_already_set();
        m.add_object("NonFiniteError", py::handle(g_nonfinite));
        py::register_exception_translator([](std::exception_ptr p) {
            try {
                if (p) std::rethrow_exception(p);
            } catch (const lsm::NonFinite &e) {
                py::object exc = py::reinterpret_steal<py::object>(PyObject_CallFunction(g_nonfinite, "s", e.message().c_str()));
                if (!exc) return;  // the call's own error stays set
                const auto opt = [](int64_t v) { return v < 0 ? py::object(py::none()) : py::object(py::int_(v)); };
                exc.attr("trial") = opt(e.trial);
                exc.attr("liquid") = opt(e.liquid);
                exc.attr("step") = py::int_(e.step);
                exc.attr("quantity") = py::str(e.quantity);
                exc.attr("index") = py::int_(e.index);
                exc.attr("value") = py::float_(e.value);
                PyErr_SetObject(g_nonfinite, exc.ptr());
            }
        });
    }
    py::class_<lsm::Model, ModelPtr>(m, "LsmModel", py::dynamic_attr(), "A liquid + input projection prepared for simulation (internal).")
        .def(py::init([](int sem, Arr<double> c, double dt, double v_rest, double v_thresh, Arr<double> tref, Arr<bool> inh,
                         I64 pre, I64 post, Arr<double> w, I64 dsteps, Arr<double> U, Arr<double> D, Arr<double> F, bool stp,
                         bool reset_redraw, double vr_lo, double vr_hi, I64 in_start, I64 in_post, Arr<double> in_w, int G,
                         double filter_decay, double b14_dt, double b14_gap) {
                 if (sem < 0 || sem > 2) throw py::value_error("semantics code must be 0, 1 or 2");
                 auto md = std::make_shared<lsm::Model>();
                 md->sem = sem;
                 const py::ssize_t n = inh.ndim() == 1 ? inh.shape(0) : -1;
                 if (n < 1) throw py::value_error("inhibitory must be a non-empty 1-D array");
                 if (n > lsm::MAX_NEURONS)
                     throw py::value_error("the model has " + std::to_string(n) + " neurons; allowed at most " +
                                           std::to_string(lsm::MAX_NEURONS));
                 md->n = n;
                 if (c.ndim() != 1 || c.shape(0) != 6) throw py::value_error("constants must be shaped (6,)");
                 md->c.assign(c.data(), c.data() + 6);
                 need_finite(md->c.data(), 6, "constants");
                 if (sem != lsm::BEE)  // exact: Pmm, Pee, Pii; spinnaker: exp_TC, decay_E, decay_I (and init_E, init_I)
                     for (int j : sem == lsm::EXACT ? std::vector<int>{0, 4, 5} : std::vector<int>{0, 2, 3, 4, 5})
                         if (!(md->c[j] >= 0.0 && md->c[j] <= 1.0))
                             throw py::value_error("constants[" + std::to_string(j) + "]=" + num(md->c[j]) +
                                                   " is out of range; allowed [0, 1] (a decay factor over one step)");
                 if (!(std::isfinite(dt) && dt > 0 && dt <= lsm::VALUE_MAX))
                     throw py::value_error("dt=" + num(dt) + " is out of range; allowed (0, " + num(lsm::VALUE_MAX) + "] ms");
                 md->dt = dt;
                 md->v_rest = need_value(v_rest, "v_rest");
                 md->v_thresh = need_value(v_thresh, "v_thresh");
                 {
                     const std::vector<double> t = vec_f(tref, n, "tref");
                     md->tref.assign(t.begin(), t.end());
                 }
                 md->tref.resize(lsm::padded(n), 0.0);
                 md->inh.assign(inh.data(), inh.data() + n);
                 const py::ssize_t S = pre.ndim() == 1 ? pre.shape(0) : -1;
                 if (S < 0) throw py::value_error("pre must be 1-D");
                 if (S > lsm::MAX_SYNAPSES)
                     throw py::value_error("the model has " + std::to_string(S) + " synapses; allowed at most " +
                                           std::to_string(lsm::MAX_SYNAPSES));
                 need_1d(post, S, "post");
                 need_1d(w, S, "weight");
                 need_1d(dsteps, S, "delay_steps");
                 need_1d(U, S, "U");
                 need_1d(D, S, "D");
                 need_1d(F, S, "F");
                 need_finite(w.data(), S, "weight");
                 int64_t dmax = 0;
                 for (py::ssize_t s = 0; s < S; ++s) {
                     if (pre.data()[s] < 0 || pre.data()[s] >= n || post.data()[s] < 0 || post.data()[s] >= n)
                         throw py::value_error("synapse end points must be in [0, " + std::to_string(n - 1) + "]");
                     if (dsteps.data()[s] < 0 || dsteps.data()[s] > lsm::MAX_DELAY_STEPS)
                         throw py::value_error("delay steps must be in [0, " + std::to_string(lsm::MAX_DELAY_STEPS) + "]");
                     dmax = std::max<int64_t>(dmax, dsteps.data()[s]);
                 }
                 // the (neuron, delay) buckets of the CSR and, spinnaker, the ring slots of a trial
                 lsm::checked_mul(lsm::padded(n), dmax + 2, lsm::MAX_CELLS, "neurons x delay slots");
                 if (stp) {
                     need_finite(U.data(), S, "U");
                     for (py::ssize_t s = 0; s < S; ++s)
                         if (!(D.data()[s] >= 0 && D.data()[s] <= lsm::VALUE_MAX) || !(F.data()[s] >= 0 && F.data()[s] <= lsm::VALUE_MAX))
                             throw py::value_error("STP D and F must be in [0, " + num(lsm::VALUE_MAX) + "] ms");
                 }
                 md->build(pre.data(), post.data(), w.data(), dsteps.data(), U.data(), D.data(), F.data(), S);
                 if (sem == lsm::BEE && !md->hold_ok)
                     throw py::value_error("tau_refrac / dt is out of range for the bee semantics: a refractory hold of more "
                                           "than 65535 steps (dt=" + std::to_string(dt) + " ms); allowed at most 65535 steps");
                 md->stp = stp;
                 if (stp) md->build_stp_table();
                 md->reset_redraw = reset_redraw;
                 md->vr_lo = need_value(vr_lo, "vr_lo");
                 md->vr_hi = need_value(vr_hi, "vr_hi", vr_lo);
                 if (in_start.ndim() != 1 || in_start.shape(0) < 1) throw py::value_error("in_start must be 1-D, non-empty");
                 md->n_inputs = in_start.shape(0) - 1;
                 md->in_start.assign(in_start.data(), in_start.data() + in_start.shape(0));
                 const py::ssize_t P = in_post.ndim() == 1 ? in_post.shape(0) : -1;
                 need_1d(in_w, P, "input weight");
                 if (md->in_start[0] != 0 || md->in_start.back() != P) throw py::value_error("in_start must run from 0 to len(in_post)");
                 for (int64_t u = 0; u < md->n_inputs; ++u)
                     if (md->in_start[u + 1] < md->in_start[u]) throw py::value_error("in_start must be non-decreasing");
                 md->in_post.resize(P);
                 for (py::ssize_t s = 0; s < P; ++s) {
                     const int64_t q = in_post.data()[s];
                     if (q < 0 || q >= n) throw py::value_error("input targets must be in [0, " + std::to_string(n - 1) + "]");
                     md->in_post[s] = (int32_t)q;
                 }
                 md->in_w.assign(in_w.data(), in_w.data() + P);
                 need_finite(md->in_w.data(), P, "input weight");
                 md->index_inputs();
                 if (G < 0 || G > (1 << 20)) throw py::value_error("G=" + std::to_string(G) + " is out of range; allowed [0, 2**20]");
                 md->G = G;
                 if (!(filter_decay >= 0.0 && filter_decay <= 1.0))
                     throw py::value_error("filter_decay=" + std::to_string(filter_decay) + " is out of range; allowed [0, 1]");
                 md->fdecay = filter_decay;
                 if (b14_dt != 0.0 || b14_gap != 0.0) {
                     if (sem != lsm::EXACT) throw py::value_error("the Brian 1.4 refractoriness (b14_dt > 0) is a rule of the exact semantics only");
                     if (!(std::isfinite(b14_dt) && b14_dt > 0 && b14_dt <= 1e3))
                         throw py::value_error("b14_dt=" + num(b14_dt) + " is out of range; allowed (0, 1000] s");
                     if (!(std::isfinite(b14_gap) && b14_gap >= 0 && b14_gap <= 1e3))
                         throw py::value_error("b14_gap=" + num(b14_gap) + " is out of range; allowed [0, 1000] s");
                     md->b14 = true;
                     md->b14_dt = b14_dt;
                     md->b14_gap = b14_gap;
                 }
                 return md;
             }),
             py::arg("semantics"), py::arg("constants"), py::arg("dt"), py::arg("v_rest"), py::arg("v_thresh"), py::arg("tref"),
             py::arg("inhibitory"), py::arg("pre"), py::arg("post"), py::arg("weight"), py::arg("delay_steps"), py::arg("U"),
             py::arg("D"), py::arg("F"), py::arg("stp"), py::arg("reset_redraw"), py::arg("vr_lo"), py::arg("vr_hi"),
             py::arg("in_start"), py::arg("in_post"), py::arg("in_weight"), py::arg("G"), py::arg("filter_decay"), py::arg("b14_dt") = 0.0, py::arg("b14_gap") = 0.0)
        .def_property_readonly("filter_decay", [](const lsm::Model &md) { return md.fdecay; })
        .def_property_readonly("n", [](const lsm::Model &md) { return md.n; })
        .def_property_readonly("n_synapses", [](const lsm::Model &md) { return md.n_syn; })
        .def_property_readonly("dmax", [](const lsm::Model &md) { return md.dmax; })
        .def_property_readonly("float32_weights", [](const lsm::Model &md) { return md.w32; })
        .def_property_readonly("tref_by_type", [](const lsm::Model &md) { return md.tref_typed; })
        .def_property_readonly("input_pool_size", [](const lsm::Model &md) { return (int64_t)md.in_pool.size(); })
        .def_property_readonly("G", [](const lsm::Model &md) { return md.G; })
        .def_property_readonly("n_inputs", [](const lsm::Model &md) { return md.n_inputs; })
        .def_property_readonly("csr_order", [](const lsm::Model &md) {
            return py::array_t<int64_t>(md.orig.size(), md.orig.data());
        });

    py::class_<LsmConfig, ConfigPtr>(m, "LsmTrialConfig", "How one trial of a model starts (internal).")
        .def(py::init(&make_config), py::arg("model"), py::arg("v_init"), py::arg("i_offset"), py::arg("v_reset"), py::arg("seed"),
             py::arg("sigma"), py::arg("noise") = py::none(), py::arg("reset_values") = py::none(),
             py::arg("synapse_alive") = py::none(), py::arg("neuron_alive") = py::none());

    py::class_<PyTrial>(m, "LsmTrial",
                        "One running trial of a model (internal; see lsmarm.backends.native). One thread at a time: "
                        "step and run belong to the thread that last reset it, and a call while another thread's "
                        "call runs raises RuntimeError.")
        .def(py::init([](ModelPtr md, int64_t history_limit) {
                 need_obj(md, "model", "LsmModel");
                 if (history_limit < 0) throw py::value_error("history_limit must be >= 0");
                 auto t = new PyTrial();
                 t->model = md;
                 t->hist_max = std::min<size_t>((size_t)history_limit, HIST_MAX);
                 return t;
             }),
             py::arg("model"), py::arg("history_limit") = (int64_t)HIST_MAX,
             "history_limit: most inputs kept for tracing a non-finite state to its first step (tests)")
        .def("reset",
             [](PyTrial &t, ConfigPtr cfg) {
                 need_obj(cfg, "config", "LsmTrialConfig");
                 lsm::GuardedCall use(t.guard, TRIAL);
                 fit_config(*t.model, *cfg, "config");
                 t.ready = false;
                 t.cfg = cfg;
                 t.trial.reset(*t.model, *cfg);
                 t.start();
                 t.guard.owner = std::this_thread::get_id();
                 t.ready = true;
             },
             py::arg("config"))
        .def("step",
             [](PyTrial &t, I64 active) {
                 lsm::GuardedCall use(t.guard, TRIAL);
                 if (!t.ready) throw py::value_error("reset the trial before stepping");
                 t.guard.check_owner(TRIAL);
                 const lsm::Model &md = *t.model;
                 if (active.ndim() != 1 || active.shape(0) != md.G)
                     throw py::value_error("active must be shaped (" + std::to_string(md.G) + ",), got " + shape_str(active));
                 check_active(active.data(), md.G, md);
                 const bool kept = t.record(active.data(), 1);
                 t.trial.step(active.data());
                 if (!kept || ++t.since >= lsm::CHECK_EVERY) {  // without a history: every step
                     t.since = 0;
                     t.check();
                 }
                 py::array_t<bool> out(md.n);
                 bool *o = out.mutable_data();
                 std::fill(o, o + md.n, false);
                 for (int32_t i : t.trial.spikes) o[i] = true;
                 return out;
             },
             py::arg("active"))
        .def("run",
             [](PyTrial &t, py::object active_obj, bool record_spikes, bool record_v, bool record_filtered) {
                 lsm::GuardedCall use(t.guard, TRIAL);
                 if (!t.ready) throw py::value_error("reset the trial before running");
                 t.guard.check_owner(TRIAL);
                 const lsm::Model &md = *t.model;
                 I64 active = as_active(active_obj, md.G, "active");
                 const py::ssize_t T = active.shape(0), n = md.n;
                 check_active(active.data(), active.size(), md);
                 elements({T, n}, "steps x neurons");
                 py::object spk = py::none(), vv = py::none(), ff = py::none();
                 bool *ps = nullptr;
                 double *pv = nullptr, *pf = nullptr;
                 if (record_spikes) {
                     auto a = bool_rows(T, n);
                     ps = a.mutable_data();
                     spk = a;
                 }
                 if (record_v) {
                     py::array_t<double> a({T, n});
                     pv = a.mutable_data();
                     vv = a;
                 }
                 if (record_filtered) {
                     auto a = aligned_rows(T, n);
                     pf = a.mutable_data();
                     ff = a;
                 }
                 const bool kept = t.record(active.data(), T);
                 {
                     py::gil_scoped_release rel;
                     // without a history, a run that continues a trial replays from a copy of its state
                     std::optional<lsm::Trial> snap;
                     if (!kept && t.trial.k > 0) snap.emplace(t.trial.snapshot());
                     try {
                         if (kept)
                             run_open(t.trial, active.data(), T, ps, pv, pf);
                         else
                             run_open_checked(t.trial, active.data(), T, ps, pv, pf, [&]() {
                                 if (snap) return snap->snapshot();
                                 lsm::Trial fresh;
                                 fresh.reset(md, *t.cfg);
                                 return fresh;
                             });
                     } catch (lsm::NonFinite &) {
                         t.ready = false;
                         if (kept) t.replay();
                         throw;
                     }
                 }
                 t.since = 0;  // run_open checked the state after its last step
                 return py::make_tuple(spk, vv, ff);
             },
             py::arg("active"), py::arg("record_spikes") = true, py::arg("record_v") = false, py::arg("record_filtered") = true)
        .def("read_filter",
             [](PyTrial &t) {
                 lsm::GuardedCall use(t.guard, TRIAL);
                 py::array_t<double> out(t.model->n);
                 if (!t.ready)
                     std::fill(out.mutable_data(), out.mutable_data() + out.size(), 0.0);
                 else
                     t.trial.read_all(out.mutable_data());
                 return out;
             })
        .def_property_readonly("k",
                               [](PyTrial &t) {
                                   lsm::GuardedCall use(t.guard, TRIAL);
                                   return t.trial.k;
                               })
        .def_property_readonly("v",
                               [](PyTrial &t) {
                                   lsm::GuardedCall use(t.guard, TRIAL);
                                   if (!t.trial.M) throw py::value_error("reset the trial before reading its state");
                                   return py::array_t<double>(t.model->n, t.trial.v.data());
                               })
        .def_property_readonly("ie",
                               [](PyTrial &t) {
                                   lsm::GuardedCall use(t.guard, TRIAL);
                                   if (!t.trial.M) throw py::value_error("reset the trial before reading its state");
                                   return py::array_t<double>(t.model->n, t.trial.pie());
                               })
        .def_property_readonly("ii", [](PyTrial &t) {
            lsm::GuardedCall use(t.guard, TRIAL);
            if (!t.trial.M) throw py::value_error("reset the trial before reading its state");
            return py::array_t<double>(t.model->n, t.trial.pii());
        });

    m.def(
        "lsm_batch_open_loop",
        [](std::vector<ModelPtr> models, std::vector<ConfigPtr> cfgs, std::vector<py::object> actives, int threads,
           bool record_spikes, bool record_v, bool record_filtered, py::object out_filtered) {
            const size_t B = cfgs.size();
            if (models.size() != B || actives.size() != B)
                throw py::value_error("models, configs and actives must have the same length, got " + std::to_string(models.size()) +
                                      ", " + std::to_string(B) + " and " + std::to_string(actives.size()));
            need_threads(threads);
            for (size_t b = 0; b < B; ++b) {
                need_obj(models[b], "models[" + std::to_string(b) + "]", "LsmModel");
                need_obj(cfgs[b], "configs[" + std::to_string(b) + "]", "LsmTrialConfig");
                fit_config(*models[b], *cfgs[b], "configs[" + std::to_string(b) + "]");
            }
            std::vector<I64> act;
            act.reserve(B);
            std::vector<bool *> ps(B, nullptr);
            std::vector<double *> pv(B, nullptr), pf(B, nullptr);
            py::list spk_l, v_l, f_l;
            double *outp = nullptr;
            py::ssize_t out_T = 0, out_n = 0;
            if (!out_filtered.is_none()) {
                auto o = py::array_t<double, py::array::c_style>::ensure(out_filtered);
                if (!o || !o.writeable() || o.ndim() != 3 || (size_t)o.shape(0) != B || o.ptr() != out_filtered.ptr())
                    throw py::value_error("out must be a writeable C-contiguous float64 array shaped (trials, steps, neurons)");
                outp = o.mutable_data();
                out_T = o.shape(1);
                out_n = o.shape(2);
            }
            for (size_t b = 0; b < B; ++b) {
                const lsm::Model &md = *models[b];
                act.push_back(as_active(actives[b], md.G, "active"));
                const py::ssize_t T = act[b].shape(0), n = md.n;
                check_active(act[b].data(), act[b].size(), md);
                elements({T, n}, "steps x neurons");
                if (outp && (out_T != T || out_n != n))
                    throw py::value_error("out must be shaped (trials, steps, neurons): trial " + std::to_string(b) + " has " +
                                          std::to_string(T) + " steps of " + std::to_string(n) + " neurons, out (" +
                                          std::to_string(B) + ", " + std::to_string(out_T) + ", " + std::to_string(out_n) + ")");
            }
            for (size_t b = 0; b < B; ++b) {
                const py::ssize_t T = act[b].shape(0), n = models[b]->n;
                if (record_spikes) {
                    auto a = bool_rows(T, n);
                    ps[b] = a.mutable_data();
                    spk_l.append(a);
                } else {
                    spk_l.append(py::none());
                }
                if (record_v) {
                    py::array_t<double> a({T, n});
                    pv[b] = a.mutable_data();
                    v_l.append(a);
                } else {
                    v_l.append(py::none());
                }
                if (outp) {
                    pf[b] = outp + (size_t)b * out_T * n;
                    f_l.append(py::none());
                } else if (record_filtered) {
                    auto a = aligned_rows(T, n);
                    pf[b] = a.mutable_data();
                    f_l.append(a);
                } else {
                    f_l.append(py::none());
                }
            }
            std::vector<const int64_t *> ap(B);
            std::vector<int64_t> Ts(B);
            for (size_t b = 0; b < B; ++b) {
                ap[b] = act[b].data();
                Ts[b] = act[b].shape(0);
            }
            {
                py::gil_scoped_release rel;
                lsm::parallel_for((int64_t)B, threads, [&](int64_t b) {
                    lsm::Trial tr;
                    tr.reset(*models[b], *cfgs[b]);
                    try {
                        run_open_checked(tr, ap[b], Ts[b], ps[b], pv[b], pf[b], [&]() {
                            lsm::Trial fresh;
                            fresh.reset(*models[b], *cfgs[b]);
                            return fresh;
                        });
                    } catch (lsm::NonFinite &e) {
                        e.trial = b;
                        throw;
                    }
                });
            }
            return py::make_tuple(spk_l, v_l, f_l);
        },
        py::arg("models"), py::arg("configs"), py::arg("actives"), py::arg("threads") = 1, py::arg("record_spikes") = false,
        py::arg("record_v") = false, py::arg("record_filtered") = true, py::arg("out") = py::none());

    m.def(
        "lsm_closed_loop",
        [](std::vector<ModelPtr> models, int mode, Arr<double> grid, std::vector<Arr<double>> coefs, Arr<double> intercepts,
           Arr<double> bias, Arr<double> range, Arr<double> start, int64_t steps, Arr<bool> alive,
           std::vector<std::vector<ConfigPtr>> cfgs, int threads, bool record_outputs, bool record_spikes) {
            if (models.size() < 1) throw py::value_error("closed loop needs at least one liquid");
            if (models.size() > 4096) throw py::value_error("closed loop of " + std::to_string(models.size()) + " liquids; allowed at most 4096");
            const int L = (int)models.size();
            for (int l = 0; l < L; ++l) need_obj(models[l], "models[" + std::to_string(l) + "]", "LsmModel");
            need_threads(threads);
            std::vector<lsm::LoopShape> shapes;
            for (auto &md : models) shapes.push_back({md->n, md->G, md->n_inputs});
            const lsm::ClosedLoop cl = lsm::closed_loop_of(mode, grid, coefs, intercepts, bias, range, start, steps, alive, shapes);
            const int J = cl.J;
            const int nR = cl.mode == lsm::MONOLITHIC ? 1 : L;
            const size_t B = cfgs.size();
            for (size_t b = 0; b < B; ++b) {
                if ((int)cfgs[b].size() != L)
                    throw py::value_error("every trial needs one setup per liquid: configs[" + std::to_string(b) + "] has " +
                                          std::to_string(cfgs[b].size()) + ", the loop " + std::to_string(L) + " liquids");
                for (int l = 0; l < L; ++l) {
                    const std::string name = "configs[" + std::to_string(b) + "][" + std::to_string(l) + "]";
                    need_obj(cfgs[b][l], name, "LsmTrialConfig");
                    fit_config(*models[l], *cfgs[b][l], name);
                }
            }
            elements({(int64_t)B, steps + 1, J}, "trials x steps x outputs");
            if (record_outputs) elements({(int64_t)B, steps, nR, J}, "trials x steps x readouts x outputs");
            if (record_spikes)
                for (int l = 0; l < L; ++l) elements({(int64_t)B, steps, models[l]->n}, "trials x steps x neurons");
            py::array_t<double> command({(py::ssize_t)B, (py::ssize_t)steps + 1, (py::ssize_t)J});
            py::object outputs = py::none();
            double *po = nullptr;
            if (record_outputs) {
                py::array_t<double> a({(py::ssize_t)B, (py::ssize_t)steps, (py::ssize_t)nR, (py::ssize_t)J});
                po = a.mutable_data();
                outputs = a;
            }
            py::list spikes;
            std::vector<std::vector<uint8_t *>> sp(B, std::vector<uint8_t *>(L, nullptr));
            for (size_t b = 0; b < B; ++b) {
                py::list per;
                for (int l = 0; l < L; ++l) {
                    if (record_spikes) {
                        auto a = bool_rows(steps, models[l]->n);
                        sp[b][l] = reinterpret_cast<uint8_t *>(a.mutable_data());
                        per.append(a);
                    }
                }
                spikes.append(record_spikes ? py::object(per) : py::none());
            }
            double *pc = command.mutable_data();
            {
                py::gil_scoped_release rel;
                lsm::parallel_for((int64_t)B, threads, [&](int64_t b) {
                    const auto start_trials = [&]() {
                        std::vector<lsm::Trial> trials(L);
                        for (int l = 0; l < L; ++l) trials[l].reset(*models[l], *cfgs[b][l]);
                        return trials;
                    };
                    std::vector<lsm::Trial> trials = start_trials();
                    try {
                        try {
                            lsm::run_closed_loop(cl, trials, pc + (size_t)b * (steps + 1) * J,
                                                 po ? po + (size_t)b * steps * nR * J : nullptr, sp[b]);
                        } catch (lsm::NonFinite &) {
                            // the first non-finite value: the trial again with every step's state checked
                            std::vector<lsm::Trial> again = start_trials();
                            std::vector<double> cmd((size_t)(steps + 1) * J);
                            lsm::run_closed_loop(cl, again, cmd.data(), nullptr, std::vector<uint8_t *>(L, nullptr), 1);
                            throw;
                        }
                    } catch (lsm::NonFinite &e) {
                        e.trial = b;
                        throw;
                    }
                });
            }
            return py::make_tuple(command, outputs, spikes);
        },
        py::arg("models"), py::arg("mode"), py::arg("grid"), py::arg("coefs"), py::arg("intercepts"), py::arg("bias"),
        py::arg("range"), py::arg("start"), py::arg("steps"), py::arg("column_alive"), py::arg("configs"), py::arg("threads") = 1,
        py::arg("record_outputs") = false, py::arg("record_spikes") = false);

    m.def(
        "lsm_torque_loop",
        [](ModelPtr model, std::vector<ConfigPtr> cfgs, Arr<double> grid, Arr<double> coef, Arr<double> intercept,
           Arr<double> bias, Arr<double> range, Arr<double> start, int64_t steps, Arr<double> q0, Arr<double> qd0,
           Arr<double> targets, int64_t delay, int substeps, double h, Arr<double> arm, int threads, bool record_spikes) {
            need_obj(model, "model", "LsmModel");
            need_threads(threads);
            lsm::TorqueLoop tl;
            if (grid.ndim() != 2 || grid.shape(0) != 6 || grid.shape(1) < 1)
                throw py::value_error("grid must be shaped (6, M >= 1), got " + shape_str(grid));
            if (model->G != 6 || model->n_inputs != 6 * grid.shape(1))
                throw py::value_error("the model's code must have 6 groups of M = " + std::to_string(grid.shape(1)) + " inputs");
            tl.M = grid.shape(1);
            tl.grid.assign(grid.data(), grid.data() + grid.size());
            need_finite(tl.grid.data(), grid.size(), "grid");
            for (int j = 0; j < 6; ++j)
                for (int64_t i = 1; i < tl.M; ++i)
                    if (!(tl.grid[j * tl.M + i - 1] <= tl.grid[j * tl.M + i])) tl.grid_sorted = false;
            const int64_t n = model->n;
            if (coef.ndim() != 2 || coef.shape(0) != 2 || coef.shape(1) != n)
                throw py::value_error("coef must be shaped (2, " + std::to_string(n) + "), got " + shape_str(coef));
            need_finite(coef.data(), coef.size(), "coef");
            tl.coef.assign(coef.data(), coef.data() + coef.size());
            const auto two = [](Arr<double> a, const char *name, double *dst) {
                const std::vector<double> v = vec_f(a, 2, name);
                dst[0] = v[0];
                dst[1] = v[1];
            };
            two(intercept, "intercept", tl.intercept);
            two(bias, "bias", tl.bias);
            two(range, "range", tl.range);
            two(start, "start", tl.start);
            two(q0, "q0", tl.q0);
            two(qd0, "qd0", tl.qd0);
            if (steps < 1 || steps > (int64_t(1) << 40))
                throw py::value_error("steps=" + std::to_string(steps) + " is out of range; allowed [1, 2**40]");
            tl.steps = steps;
            if (targets.ndim() != 2 || targets.shape(1) != 2 || targets.shape(0) < 1)
                throw py::value_error("targets must be shaped (R >= 1, 2), got " + shape_str(targets));
            tl.R = targets.shape(0);
            tl.targets.assign(targets.data(), targets.data() + targets.size());
            need_finite(tl.targets.data(), targets.size(), "targets");
            if (delay < 0) throw py::value_error("delay=" + std::to_string(delay) + " is out of range; allowed [0, inf)");
            tl.delay = delay;
            if (substeps < 1 || substeps > 4096) throw py::value_error("substeps must be in [1, 4096]");
            tl.substeps = substeps;
            if (!(std::isfinite(h) && h > 0 && h <= 1e3)) throw py::value_error("h=" + num(h) + " is out of range; allowed (0, 1000] s");
            tl.h = h;
            {
                const std::vector<double> a = vec_f(arm, 8, "arm");
                for (int j = 0; j < 8; ++j) tl.arm[j] = a[j];
            }
            const size_t B = cfgs.size();
            for (size_t b = 0; b < B; ++b) {
                const std::string name = "configs[" + std::to_string(b) + "]";
                need_obj(cfgs[b], name, "LsmTrialConfig");
                fit_config(*model, *cfgs[b], name);
            }
            elements({(int64_t)B, steps + 1, 4}, "trials x steps x state");
            if (record_spikes) elements({(int64_t)B, steps, n}, "trials x steps x neurons");
            py::array_t<double> command({(py::ssize_t)B, (py::ssize_t)steps + 1, (py::ssize_t)2});
            py::array_t<double> states({(py::ssize_t)B, (py::ssize_t)steps + 1, (py::ssize_t)4});
            py::list spikes;
            std::vector<uint8_t *> sp(B, nullptr);
            for (size_t b = 0; b < B; ++b) {
                if (record_spikes) {
                    auto a = bool_rows(steps, n);
                    sp[b] = reinterpret_cast<uint8_t *>(a.mutable_data());
                    spikes.append(a);
                } else {
                    spikes.append(py::none());
                }
            }
            double *pc = command.mutable_data(), *ps = states.mutable_data();
            {
                py::gil_scoped_release rel;
                lsm::parallel_for((int64_t)B, threads, [&](int64_t b) {
                    lsm::Trial tr;
                    tr.reset(*model, *cfgs[b]);
                    try {
                        lsm::run_torque_loop(tl, tr, pc + (size_t)b * (steps + 1) * 2, ps + (size_t)b * (steps + 1) * 4, sp[b]);
                    } catch (lsm::NonFinite &e) {
                        e.trial = b;
                        throw;
                    }
                });
            }
            return py::make_tuple(command, states, spikes);
        },
        py::arg("model"), py::arg("configs"), py::arg("grid"), py::arg("coef"), py::arg("intercept"), py::arg("bias"),
        py::arg("range"), py::arg("start"), py::arg("steps"), py::arg("q0"), py::arg("qd0"), py::arg("targets"),
        py::arg("delay"), py::arg("substeps"), py::arg("h"), py::arg("arm"), py::arg("threads") = 1,
        py::arg("record_spikes") = false,
        "The chapter-3 torque-driven planar arm's closed loop (lsm::run_torque_loop), B trials on `threads` workers.");

    m.def(
        "lsm_draw_noise",
        [](uint64_t seed, int64_t steps, int64_t n, double sigma, int64_t step0) {
            if (steps < 0 || n < 1 || step0 < 0) throw py::value_error("steps and step0 must be >= 0, n >= 1");
            if (n > lsm::MAX_NEURONS) throw py::value_error("n=" + std::to_string(n) + " is out of range; allowed [1, " + std::to_string(lsm::MAX_NEURONS) + "]");
            if (step0 > INT64_MAX - steps) throw py::value_error("step0 + steps overflows");
            if (!(std::isfinite(sigma) && sigma >= 0 && sigma <= lsm::VALUE_MAX))
                throw py::value_error("sigma=" + num(sigma) + " is out of range; allowed [0, " + num(lsm::VALUE_MAX) + "] nA");
            elements({steps, n}, "steps x n");
            py::array_t<double> out({(py::ssize_t)steps, (py::ssize_t)n});
            double *p = out.mutable_data();
            lsm::fill_noise(seed, step0, steps, n, sigma, p);
            return out;
        },
        py::arg("seed"), py::arg("steps"), py::arg("n"), py::arg("sigma"), py::arg("step0") = 0,
        "The internal noise (steps, n) nA: sigma * N(0,1) at counters (seed, step, neuron).");

    m.def(
        "lsm_draw_resets",
        [](uint64_t seed, int64_t steps, int64_t n, double lo, double hi) {
            if (steps < 0 || n < 1) throw py::value_error("steps must be >= 0, n >= 1");
            need_value(lo, "lo");
            need_value(hi, "hi", lo);
            elements({steps, n}, "steps x n");
            py::array_t<double> out({(py::ssize_t)steps, (py::ssize_t)n});
            double *p = out.mutable_data();
            for (int64_t k = 0; k < steps; ++k) lsm::fill_resets(seed, k, n, lo, hi, p + k * n);
            return out;
        },
        py::arg("seed"), py::arg("steps"), py::arg("n"), py::arg("lo"), py::arg("hi"),
        "The internal per-spike reset draws (steps, n) mV: lo + (hi - lo) U[0,1) at counters (seed, step, neuron).");

    m.def(
        "lsm_set_isa",
        [](const std::string &isa) {
            const int lvl = isa == "auto" ? -1 : isa == "avx512" ? 2 : isa == "avx2" ? 1 : isa == "sse2" ? 0 : -2;
            if (lvl == -2) throw py::value_error("isa=" + isa + " is not allowed; choose 'auto', 'avx512', 'avx2' or 'sse2'");
            if (!lsm::set_isa(lvl)) throw py::value_error("isa='" + isa + "' is not supported by this CPU");
            const int cur = lsm::isa_level();
            return std::string(cur == 2 ? "avx512" : cur == 1 ? "avx2" : "sse2");
        },
        py::arg("isa"), "Choose the vector loops' instruction set (same results); returns the one in use.");

    m.def(
        "lsm_encode_index",
        [](Arr<double> grid, Arr<double> values) {
            if (grid.ndim() != 1 || grid.shape(0) < 1) throw py::value_error("grid must be a non-empty 1-D array");
            const int64_t M = grid.shape(0);
            const double *g = grid.data();
            bool sorted = true;
            for (int64_t i = 1; i < M; ++i) sorted = sorted && g[i - 1] <= g[i];
            py::array_t<int64_t> out(values.size());
            for (py::ssize_t i = 0; i < values.size(); ++i)
                out.mutable_data()[i] = lsm::encode_index(g, M, sorted, values.data()[i]);
            return out;
        },
        py::arg("grid"), py::arg("values"),
        "The closed loop's encoder on one grid: argmin |grid - value| (first on ties), NaN -> -1 (tests).");

    m.def(
        "lsm_readout_dots",
        [](Arr<double> x, Arr<double> coef) {
            if (x.ndim() != 1) throw py::value_error("x must be 1-D, got shape " + shape_str(x));
            const int64_t n = x.shape(0);
            if (coef.ndim() != 2 || coef.shape(1) != n || coef.shape(0) > (1 << 20))
                throw py::value_error("coef must be shaped (J <= 2**20, " + std::to_string(n) + "), got " + shape_str(coef));
            const int J = (int)coef.shape(0);
            py::array_t<double> out(J);
            {
                py::gil_scoped_release rel;
                lsm::readout_dots(x.data(), coef.data(), J, n, out.mutable_data());
            }
            return out;
        },
        py::arg("x"), py::arg("coef"),
        "coef @ x (J,) summed as the kernel's closed loops sum their readouts (the same bits on every instruction set).");

    m.def(
        "lsm_numpy_uniforms",
        [](uint64_t seed, Arr<double> lo, Arr<double> hi, int64_t n) {
            if (lo.ndim() != 1 || hi.ndim() != 1 || lo.shape(0) != hi.shape(0))
                throw py::value_error("lo and hi must be 1-D arrays of one length");
            if (n < 0) throw py::value_error("n=" + std::to_string(n) + " is out of range; allowed >= 0");
            const py::ssize_t k = lo.shape(0);
            elements({k, n}, "len(lo) x n");
            for (py::ssize_t j = 0; j < k; ++j)
                if (!std::isfinite(lo.data()[j]) || !std::isfinite(hi.data()[j]) || !std::isfinite(hi.data()[j] - lo.data()[j]))
                    throw py::value_error("lo, hi and hi - lo must be finite");
                else if (hi.data()[j] < lo.data()[j])
                    throw py::value_error("hi < lo at " + std::to_string(j) + "; allowed lo <= hi (as numpy's uniform)");
            py::array_t<double> out({k, (py::ssize_t)n});
            lsm::numpy_uniforms(seed, lo.data(), hi.data(), k, n, out.mutable_data());
            return out;
        },
        py::arg("seed"), py::arg("lo"), py::arg("hi"), py::arg("n"),
        "numpy.random.default_rng(seed).uniform(lo[j], hi[j], n) for each j in turn from one generator, "
        "bit for bit, as a (len(lo), n) array (the per-trial constants without numpy's per-call cost).");

    m.def(
        "lsm_floor",
        [](int64_t n, int64_t steps, uint64_t seed, double sigma, int64_t trials, int threads, int noise_rows) {
            if (n < 1 || steps < 1) throw py::value_error("n and steps must be >= 1");
            if (n > lsm::MAX_NEURONS) throw py::value_error("n=" + std::to_string(n) + " is out of range; allowed [1, " + std::to_string(lsm::MAX_NEURONS) + "]");
            if (!(std::isfinite(sigma) && sigma >= 0 && sigma <= lsm::VALUE_MAX))
                throw py::value_error("sigma=" + num(sigma) + " is out of range; allowed [0, " + num(lsm::VALUE_MAX) + "] nA");
            if (noise_rows < 1 || noise_rows > lsm::NOISE_ROWS)
                throw py::value_error("noise_rows=" + std::to_string(noise_rows) + " is out of range; allowed [1, " +
                                      std::to_string(lsm::NOISE_ROWS) + "]");
            if (trials < 1 || trials > (1 << 20)) throw py::value_error("trials=" + std::to_string(trials) + " is out of range; allowed [1, 2**20]");
            need_threads(threads);
            py::gil_scoped_release rel;
            std::vector<double> chk((size_t)trials);
            lsm::parallel_for(trials, threads, [&](int64_t b) { chk[b] = lsm::floor_trial(n, steps, seed + (uint64_t)b, sigma, noise_rows); });
            double s = 0.0;
            for (double c : chk) s += c;
            return s;
        },
        py::arg("n"), py::arg("steps"), py::arg("seed"), py::arg("sigma") = 1.0, py::arg("trials") = 1,
        py::arg("threads") = 1, py::arg("noise_rows") = lsm::NOISE_ROWS,
        "Benchmark floor: `trials` floor trials (a trial's Gaussian noise, `noise_rows` steps at a time as a trial "
        "draws it, plus one pass over the neuron arrays per step, floor_trial; seeds seed, seed + 1, ...) on "
        "`threads` workers.");

    void register_unitcost(py::module_ & m);  // native/unitcost.cpp: the bench's unit costs (lsmarm.bench)
    register_unitcost(m);
}
