// Python bindings of the LSM simulator (lsmarm._kernel.lsm_*). The Python-facing API with full
// argument checking is lsmarm.backends.native; these functions re-check shapes, dtypes and ranges so
// that a direct caller also gets an exception rather than undefined behaviour.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "lsm.hpp"

namespace py = pybind11;

namespace {

template <class T>
using Arr = py::array_t<T, py::array::c_style | py::array::forcecast>;
using I64 = py::array_t<int64_t, py::array::c_style>;

std::string shape_str(const py::array &a) {
    std::string s = "(";
    for (py::ssize_t d = 0; d < a.ndim(); ++d) s += std::to_string(a.shape(d)) + (a.ndim() == 1 || d + 1 < a.ndim() ? "," : "");
    return s + ")";
}

void need_1d(const py::array &a, py::ssize_t n, const char *name) {
    if (a.ndim() != 1 || a.shape(0) != n)
        throw py::value_error(std::string(name) + " must be shaped (" + std::to_string(n) + ",), got " + shape_str(a));
}

void need_finite(const double *p, py::ssize_t n, const char *name) {
    for (py::ssize_t i = 0; i < n; ++i)
        if (!std::isfinite(p[i])) throw py::value_error(std::string(name) + " contains NaN or infinity");
}

std::vector<double> vec_f(const Arr<double> &a, py::ssize_t n, const char *name) {
    need_1d(a, n, name);
    need_finite(a.data(), n, name);
    return std::vector<double>(a.data(), a.data() + n);
}

struct LsmConfig : lsm::TrialConfig {
    py::object keep_noise, keep_resets;
};

using ModelPtr = std::shared_ptr<lsm::Model>;

struct PyTrial {
    ModelPtr model;
    std::shared_ptr<LsmConfig> cfg;  // keeps the noise / reset arrays alive
    lsm::Trial trial;
    bool ready = false;
};

std::shared_ptr<LsmConfig> make_config(const ModelPtr &m, const Arr<double> &v_init, const Arr<double> &i_offset,
                                      const Arr<double> &v_reset, uint64_t seed, double sigma, py::object noise,
                                      py::object resets, py::object synapse_alive, py::object neuron_alive) {
    auto c = std::make_shared<LsmConfig>();
    const py::ssize_t n = m->n;
    c->v_init = vec_f(v_init, n, "v_init");
    c->i_offset = vec_f(i_offset, n, "i_offset");
    c->v_reset = vec_f(v_reset, n, "v_reset");
    c->seed = seed;
    if (!std::isfinite(sigma) || sigma < 0) throw py::value_error("noise_sigma=" + std::to_string(sigma) + " is out of range; allowed [0, inf) nA");
    c->sigma = sigma;
    auto rows = [&](py::object obj, const char *name, const double *&ptr, int64_t &nrows, py::object &keep) {
        if (obj.is_none()) return;
        Arr<double> a = Arr<double>::ensure(obj);
        if (!a) throw py::value_error(std::string(name) + " must be a float array");
        if (a.ndim() != 2 || a.shape(1) != n || a.shape(0) < 1)
            throw py::value_error(std::string(name) + " must be shaped (steps >= 1, " + std::to_string(n) + "), got " + shape_str(a));
        need_finite(a.data(), a.size(), name);
        keep = a;
        ptr = a.data();
        nrows = a.shape(0);
    };
    rows(noise, "noise", c->noise, c->noise_rows, c->keep_noise);
    rows(resets, "reset_values", c->resets, c->reset_rows, c->keep_resets);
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

// run T steps of an open-loop trial; outputs may be null
void run_open(lsm::Trial &tr, const int64_t *act, int64_t T, bool *spk, double *vout, double *filt) {
    const int64_t n = tr.M->n, G = tr.M->G;
    tr.noise_block = 1;  // see Trial::noise_block
    for (int64_t t = 0; t < T; ++t) {
        tr.advance(act + t * G, filt ? filt + t * n : nullptr, spk ? spk + t * n : nullptr);
        if (vout) std::copy(tr.v.begin(), tr.v.begin() + n, vout + t * n);
    }
    lsm::store_fence();  // the filt rows' streaming stores, before the caller or another thread reads them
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

}  // namespace

void register_lsm(py::module_ &m) {
    py::class_<lsm::Model, ModelPtr>(m, "LsmModel", py::dynamic_attr(), "A liquid + input projection prepared for simulation (internal).")
        .def(py::init([](int sem, Arr<double> c, double dt, double v_rest, double v_thresh, Arr<double> tref, Arr<bool> inh,
                         I64 pre, I64 post, Arr<double> w, I64 dsteps, Arr<double> U, Arr<double> D, Arr<double> F, bool stp,
                         bool reset_redraw, double vr_lo, double vr_hi, I64 in_start, I64 in_post, Arr<double> in_w, int G,
                         double filter_decay) {
                 if (sem < 0 || sem > 2) throw py::value_error("semantics code must be 0, 1 or 2");
                 auto md = std::make_shared<lsm::Model>();
                 md->sem = sem;
                 const py::ssize_t n = inh.ndim() == 1 ? inh.shape(0) : -1;
                 if (n < 1) throw py::value_error("inhibitory must be a non-empty 1-D array");
                 md->n = n;
                 if (c.ndim() != 1 || c.shape(0) != 6) throw py::value_error("constants must be shaped (6,)");
                 md->c.assign(c.data(), c.data() + 6);
                 need_finite(md->c.data(), 6, "constants");
                 if (!(std::isfinite(dt) && dt > 0))
                     throw py::value_error("dt=" + std::to_string(dt) + " is out of range; allowed (0, inf) ms");
                 md->dt = dt;
                 md->v_rest = v_rest;
                 md->v_thresh = v_thresh;
                 {
                     const std::vector<double> t = vec_f(tref, n, "tref");
                     md->tref.assign(t.begin(), t.end());
                 }
                 md->tref.resize(lsm::padded(n), 0.0);
                 md->inh.assign(inh.data(), inh.data() + n);
                 const py::ssize_t S = pre.ndim() == 1 ? pre.shape(0) : -1;
                 if (S < 0) throw py::value_error("pre must be 1-D");
                 need_1d(post, S, "post");
                 need_1d(w, S, "weight");
                 need_1d(dsteps, S, "delay_steps");
                 need_1d(U, S, "U");
                 need_1d(D, S, "D");
                 need_1d(F, S, "F");
                 need_finite(w.data(), S, "weight");
                 for (py::ssize_t s = 0; s < S; ++s) {
                     if (pre.data()[s] < 0 || pre.data()[s] >= n || post.data()[s] < 0 || post.data()[s] >= n)
                         throw py::value_error("synapse end points must be in [0, " + std::to_string(n - 1) + "]");
                     if (dsteps.data()[s] < 0 || dsteps.data()[s] > 100000)
                         throw py::value_error("delay steps must be in [0, 100000]");
                 }
                 if (stp) {
                     need_finite(U.data(), S, "U");
                     for (py::ssize_t s = 0; s < S; ++s)
                         if (!(D.data()[s] >= 0) || !(F.data()[s] >= 0)) throw py::value_error("STP D and F must be >= 0 ms");
                 }
                 md->build(pre.data(), post.data(), w.data(), dsteps.data(), U.data(), D.data(), F.data(), S);
                 if (sem == lsm::BEE && !md->hold_ok)
                     throw py::value_error("tau_refrac / dt is out of range for the bee semantics: a refractory hold of more "
                                           "than 65535 steps (dt=" + std::to_string(dt) + " ms); allowed at most 65535 steps");
                 md->stp = stp;
                 md->reset_redraw = reset_redraw;
                 md->vr_lo = vr_lo;
                 md->vr_hi = vr_hi;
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
                 if (G < 0) throw py::value_error("G must be >= 0");
                 md->G = G;
                 if (!(filter_decay >= 0.0 && filter_decay <= 1.0))
                     throw py::value_error("filter_decay=" + std::to_string(filter_decay) + " is out of range; allowed [0, 1]");
                 md->fdecay = filter_decay;
                 return md;
             }),
             py::arg("semantics"), py::arg("constants"), py::arg("dt"), py::arg("v_rest"), py::arg("v_thresh"), py::arg("tref"),
             py::arg("inhibitory"), py::arg("pre"), py::arg("post"), py::arg("weight"), py::arg("delay_steps"), py::arg("U"),
             py::arg("D"), py::arg("F"), py::arg("stp"), py::arg("reset_redraw"), py::arg("vr_lo"), py::arg("vr_hi"),
             py::arg("in_start"), py::arg("in_post"), py::arg("in_weight"), py::arg("G"), py::arg("filter_decay"))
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

    py::class_<LsmConfig, std::shared_ptr<LsmConfig>>(m, "LsmTrialConfig", "How one trial of a model starts (internal).")
        .def(py::init(&make_config), py::arg("model"), py::arg("v_init"), py::arg("i_offset"), py::arg("v_reset"), py::arg("seed"),
             py::arg("sigma"), py::arg("noise") = py::none(), py::arg("reset_values") = py::none(),
             py::arg("synapse_alive") = py::none(), py::arg("neuron_alive") = py::none());

    py::class_<PyTrial>(m, "LsmTrial", "One running trial of a model (internal; see lsmarm.backends.native).")
        .def(py::init([](ModelPtr md) {
                 auto t = new PyTrial();
                 t->model = md;
                 return t;
             }),
             py::arg("model"))
        .def("reset",
             [](PyTrial &t, std::shared_ptr<LsmConfig> cfg) {
                 t.cfg = cfg;
                 t.trial.reset(*t.model, *cfg);
                 t.ready = true;
             },
             py::arg("config"))
        .def("step",
             [](PyTrial &t, I64 active) {
                 if (!t.ready) throw py::value_error("reset the trial before stepping");
                 const lsm::Model &md = *t.model;
                 if (active.ndim() != 1 || active.shape(0) != md.G)
                     throw py::value_error("active must be shaped (" + std::to_string(md.G) + ",), got " + shape_str(active));
                 check_active(active.data(), md.G, md);
                 t.trial.step(active.data());
                 py::array_t<bool> out(md.n);
                 bool *o = out.mutable_data();
                 std::fill(o, o + md.n, false);
                 for (int32_t i : t.trial.spikes) o[i] = true;
                 return out;
             },
             py::arg("active"))
        .def("run",
             [](PyTrial &t, py::object active_obj, bool record_spikes, bool record_v, bool record_filtered) {
                 if (!t.ready) throw py::value_error("reset the trial before running");
                 const lsm::Model &md = *t.model;
                 I64 active = as_active(active_obj, md.G, "active");
                 const py::ssize_t T = active.shape(0), n = md.n;
                 check_active(active.data(), active.size(), md);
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
                 {
                     py::gil_scoped_release rel;
                     run_open(t.trial, active.data(), T, ps, pv, pf);
                 }
                 return py::make_tuple(spk, vv, ff);
             },
             py::arg("active"), py::arg("record_spikes") = true, py::arg("record_v") = false, py::arg("record_filtered") = true)
        .def("read_filter",
             [](const PyTrial &t) {
                 py::array_t<double> out(t.model->n);
                 if (!t.ready)
                     std::fill(out.mutable_data(), out.mutable_data() + out.size(), 0.0);
                 else
                     t.trial.read_all(out.mutable_data());
                 return out;
             })
        .def_property_readonly("k", [](const PyTrial &t) { return t.trial.k; })
        .def_property_readonly("v", [](const PyTrial &t) { return py::array_t<double>(t.model->n, t.trial.v.data()); })
        .def_property_readonly("ie", [](const PyTrial &t) { return py::array_t<double>(t.model->n, t.trial.pie()); })
        .def_property_readonly("ii", [](const PyTrial &t) { return py::array_t<double>(t.model->n, t.trial.pii()); });

    m.def(
        "lsm_batch_open_loop",
        [](std::vector<ModelPtr> models, std::vector<std::shared_ptr<LsmConfig>> cfgs, std::vector<py::object> actives, int threads,
           bool record_spikes, bool record_v, bool record_filtered, py::object out_filtered) {
            const size_t B = cfgs.size();
            if (models.size() != B || actives.size() != B) throw py::value_error("models, configs and actives must have the same length");
            std::vector<I64> act;
            act.reserve(B);
            std::vector<bool *> ps(B, nullptr);
            std::vector<double *> pv(B, nullptr), pf(B, nullptr);
            py::list spk_l, v_l, f_l;
            double *outp = nullptr;
            py::ssize_t out_T = 0;
            if (!out_filtered.is_none()) {
                auto o = py::array_t<double, py::array::c_style>::ensure(out_filtered);
                if (!o || !o.writeable() || o.ndim() != 3 || (size_t)o.shape(0) != B || o.ptr() != out_filtered.ptr())
                    throw py::value_error("out must be a writeable C-contiguous float64 array shaped (trials, steps, neurons)");
                outp = o.mutable_data();
                out_T = o.shape(1);
            }
            for (size_t b = 0; b < B; ++b) {
                const lsm::Model &md = *models[b];
                act.push_back(as_active(actives[b], md.G, "active"));
                const py::ssize_t T = act[b].shape(0), n = md.n;
                check_active(act[b].data(), act[b].size(), md);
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
                    auto o = py::array_t<double, py::array::c_style>::ensure(out_filtered);
                    if (o.shape(1) != T || o.shape(2) != n) throw py::value_error("out must be shaped (trials, steps, neurons)");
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
                    run_open(tr, ap[b], Ts[b], ps[b], pv[b], pf[b]);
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
           std::vector<std::vector<std::shared_ptr<LsmConfig>>> cfgs, int threads, bool record_outputs, bool record_spikes) {
            lsm::ClosedLoop cl;
            const int L = (int)models.size();
            if (L < 1) throw py::value_error("closed loop needs at least one liquid");
            if (mode < 0 || mode > 3) throw py::value_error("mode code must be 0..3");
            if (mode == lsm::SINGLE && L != 1) throw py::value_error("mode 'single' needs exactly one liquid, got " + std::to_string(L));
            cl.mode = mode;
            cl.L = L;
            if (grid.ndim() != 2) throw py::value_error("grid must be shaped (J, M)");
            const int J = (int)grid.shape(0);
            cl.J = J;
            cl.M = grid.shape(1);
            cl.steps = steps;
            if (steps < 1) throw py::value_error("steps must be >= 1");
            cl.grid.assign(grid.data(), grid.data() + grid.size());
            need_finite(cl.grid.data(), grid.size(), "grid");
            cl.grid_sorted = true;
            for (int j = 0; j < J; ++j)
                for (int64_t i = 1; i < cl.M; ++i)
                    if (!(cl.grid[j * cl.M + i - 1] <= cl.grid[j * cl.M + i])) cl.grid_sorted = false;
            const bool mono = mode == lsm::MONOLITHIC;
            const int nR = mono ? 1 : L;
            if ((int)coefs.size() != nR) throw py::value_error("expected " + std::to_string(nR) + " readout coefficient arrays, got " + std::to_string(coefs.size()));
            int64_t ntot = 0;
            for (auto &md : models) {
                if (md->G != J) throw py::value_error("every liquid's code must have J = " + std::to_string(J) + " groups");
                if (md->n_inputs != J * cl.M) throw py::value_error("the code's inputs must be J x M");
                ntot += md->n;
            }
            for (int r = 0; r < nR; ++r) {
                const int64_t nr = mono ? ntot : models[r]->n;
                const Arr<double> &C = coefs[r];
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
            const size_t B = cfgs.size();
            for (auto &c : cfgs)
                if ((int)c.size() != L) throw py::value_error("every trial needs one setup per liquid");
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
                    std::vector<lsm::Trial> trials(L);
                    for (int l = 0; l < L; ++l) trials[l].reset(*models[l], *cfgs[b][l]);
                    lsm::run_closed_loop(cl, trials, pc + (size_t)b * (steps + 1) * J,
                                         po ? po + (size_t)b * steps * nR * J : nullptr, sp[b]);
                });
            }
            return py::make_tuple(command, outputs, spikes);
        },
        py::arg("models"), py::arg("mode"), py::arg("grid"), py::arg("coefs"), py::arg("intercepts"), py::arg("bias"),
        py::arg("range"), py::arg("start"), py::arg("steps"), py::arg("column_alive"), py::arg("configs"), py::arg("threads") = 1,
        py::arg("record_outputs") = false, py::arg("record_spikes") = false);

    m.def(
        "lsm_draw_noise",
        [](uint64_t seed, int64_t steps, int64_t n, double sigma, int64_t step0) {
            if (steps < 0 || n < 1 || step0 < 0) throw py::value_error("steps and step0 must be >= 0, n >= 1");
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
        "lsm_numpy_uniforms",
        [](uint64_t seed, Arr<double> lo, Arr<double> hi, int64_t n) {
            if (lo.ndim() != 1 || hi.ndim() != 1 || lo.shape(0) != hi.shape(0))
                throw py::value_error("lo and hi must be 1-D arrays of one length");
            if (n < 0) throw py::value_error("n=" + std::to_string(n) + " is out of range; allowed >= 0");
            const py::ssize_t k = lo.shape(0);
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
            if (noise_rows < 1 || noise_rows > lsm::NOISE_ROWS)
                throw py::value_error("noise_rows=" + std::to_string(noise_rows) + " is out of range; allowed [1, " +
                                      std::to_string(lsm::NOISE_ROWS) + "]");
            if (trials < 1) throw py::value_error("trials must be >= 1");
            if (threads < 1) throw py::value_error("threads must be >= 1");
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
}
