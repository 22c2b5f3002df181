// The SpiNNaker integer core: sPyNNaker 7.4.1's IF_curr_exp tick on raw s16.15 / u0.32 integers,
// running the 32-bit synaptic words of a spinnaker description (spinnaker/description.py). The tick
// order and every operation are documented in spinnaker/emulator.py; NumpyCore there is the readable
// reference this code must match bit for bit (tests/test_spinnaker_emulator.py).
//
// Arithmetic: mul_k = (int64 a * b) >> 15 truncated to int32 (floor, wrap); adds wrap (computed in
// int64 and truncated, every wrap counted); decay_s1615(x, d) = (int64 x * d) >> 32 (floor); ring
// buffers are uint16 and saturate at 0xFFFF (counted).
//
// Every size is checked before anything is allocated (neurons, inputs, slots, word layout, blocks, rows,
// the decoded words), input indices before a tick changes any state; one SpinCore serves one thread
// (native/guard.hpp: tick and run belong to the thread that last reset it, a call while another
// thread's call runs raises RuntimeError).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "guard.hpp"
#include "lsm.hpp"

namespace py = pybind11;

namespace {

inline int32_t wrap32(int64_t x) { return (int32_t)(uint32_t)(uint64_t)x; }

struct Word {
    int32_t target;    // index in the population
    uint16_t weight;   // weight field
    uint16_t delay;    // delay field (ticks, masked)
    uint8_t type;      // 0 exc, 1 inh
};

class SpinCore {
   public:
    SpinCore(int64_t n, int64_t npc, int64_t n_inputs, py::array_t<int32_t> r, py::array_t<int32_t> exp_tc,
             py::array_t<int32_t> v_rest, py::array_t<int32_t> v_thresh, py::array_t<int32_t> t_refract,
             py::array_t<uint32_t> decay_e, py::array_t<uint32_t> decay_i, py::array_t<uint32_t> init_e,
             py::array_t<uint32_t> init_i, int shift_e, int shift_i, int64_t slots, int ibits, int dbits,
             py::list sources)
        : n_(n), npc_(npc), n_inputs_(n_inputs), slots_(slots), ibits_(ibits), dbits_(dbits) {
        guard_.owner = std::this_thread::get_id();
        if (n < 1 || n > MAX_N) throw std::invalid_argument("n=" + std::to_string(n) + " is out of range; allowed [1, " + std::to_string(MAX_N) + "]");
        if (npc < 1) throw std::invalid_argument("neurons_per_core=" + std::to_string(npc) + " is out of range; allowed >= 1");
        if (n_inputs < 0 || n_inputs > MAX_N)
            throw std::invalid_argument("n_inputs=" + std::to_string(n_inputs) + " is out of range; allowed [0, " + std::to_string(MAX_N) + "]");
        if (slots < 1 || slots > MAX_SLOTS || (slots & (slots - 1)))
            throw std::invalid_argument("slots=" + std::to_string(slots) + " is out of range; allowed a power of two in [1, " +
                                        std::to_string(MAX_SLOTS) + "]");
        lsm::checked_mul(2 * slots, n, MAX_RING, "ring buffer entries (2 x slots x n)");
        if (ibits < 1 || dbits < 0 || ibits + 1 + dbits > 16)
            throw std::invalid_argument("idx_bits=" + std::to_string(ibits) + ", delay_bits=" + std::to_string(dbits) +
                                        " are out of range; allowed idx_bits >= 1, delay_bits >= 0, idx_bits + 1 + delay_bits <= 16");
        if (shift_e < 0 || shift_e > 15 || shift_i < 0 || shift_i > 15)
            throw std::invalid_argument("shifts must be in [0, 15]");
        shift_[0] = shift_e;
        shift_[1] = shift_i;
        r_ = vec<int32_t>(r, "r_membrane");
        exp_tc_ = vec<int32_t>(exp_tc, "exp_tc");
        v_rest_ = vec<int32_t>(v_rest, "v_rest");
        v_thresh_ = vec<int32_t>(v_thresh, "v_thresh");
        t_refract_ = vec<int32_t>(t_refract, "t_refract");
        decay_[0] = vec<uint32_t>(decay_e, "decay_E");
        decay_[1] = vec<uint32_t>(decay_i, "decay_I");
        init_[0] = vec<uint32_t>(init_e, "init_E");
        init_[1] = vec<uint32_t>(init_i, "init_I");
        n_cores_ = (n + npc - 1) / npc;
        // per source kind (0 recurrent, 1 input): rows of decoded words per source neuron, in the order
        // of the blocks (target cores ascending) and of the words within a row
        std::vector<std::vector<std::vector<Word>>> tmp(2);
        tmp[0].resize(n);
        tmp[1].resize(n_inputs);
        const uint32_t imask = (1u << ibits) - 1u, dmask = (1u << dbits) - 1u;
        int64_t decoded = 0;  // words decoded over all blocks (a block may reuse rows: bounded in total)
        py::ssize_t si = 0;
        for (py::handle h : sources) {
            const std::string where = "sources[" + std::to_string(si++) + "]";
            if (!py::isinstance<py::tuple>(h) || py::len(h) != 5)
                throw std::invalid_argument(where + " must be a (kind, n_pre, words, rows, blocks) tuple");
            py::tuple t = h.cast<py::tuple>();
            int kind;
            int64_t n_pre;
            py::array_t<uint32_t, py::array::c_style | py::array::forcecast> words;
            py::array_t<int64_t, py::array::c_style | py::array::forcecast> rows, blocks;
            try {
                kind = t[0].cast<int>();
                n_pre = t[1].cast<int64_t>();
                words = t[2].cast<py::array_t<uint32_t, py::array::c_style | py::array::forcecast>>();
                rows = t[3].cast<py::array_t<int64_t, py::array::c_style | py::array::forcecast>>();
                blocks = t[4].cast<py::array_t<int64_t, py::array::c_style | py::array::forcecast>>();
            } catch (const py::cast_error &) {
                throw std::invalid_argument(where + ": kind and n_pre must be integers, words, rows and blocks integer arrays");
            }
            if (kind != 0 && kind != 1) throw std::invalid_argument(where + ": source kind must be 0 or 1");
            if (n_pre != (kind == 0 ? n : n_inputs)) throw std::invalid_argument(where + ": source size mismatch");
            const uint32_t *W = words.data();
            const int64_t *R = rows.data();
            const int64_t nw = words.size(), nr = rows.size();
            if (blocks.ndim() != 2 || blocks.shape(1) != 6) throw std::invalid_argument(where + ": blocks must be (B, 6)");
            // first every block and row checked and the words counted, then decoded
            for (py::ssize_t b = 0; b < blocks.shape(0); ++b) {
                const int64_t *B = blocks.data(b, 0);
                const int64_t slo = B[2], shi = B[3], tlo = B[4], ro = B[5];
                // rows ro .. ro + (shi - slo) are read (a row's words run to the next row's start)
                if (slo < 0 || shi < slo || shi > n_pre || ro < 0 || ro >= nr || shi - slo > nr - 1 - ro || tlo < 0 || tlo >= n)
                    throw std::invalid_argument(where + ": block " + std::to_string(b) + " out of range");
                for (int64_t i = 0; i < shi - slo; ++i) {
                    const int64_t a = R[ro + i], e = R[ro + i + 1];
                    if (a < 0 || e > nw || e < a) throw std::invalid_argument(where + ": row pointers out of range");
                    decoded += e - a;
                    if (decoded > MAX_WORDS)
                        throw std::invalid_argument(where + ": the blocks decode to more than " + std::to_string(MAX_WORDS) + " words");
                }
            }
            for (py::ssize_t b = 0; b < blocks.shape(0); ++b) {
                const int64_t *B = blocks.data(b, 0);
                const int64_t slo = B[2], shi = B[3], tlo = B[4], ro = B[5];
                for (int64_t i = 0; i < shi - slo; ++i) {
                    const int64_t a = R[ro + i], e = R[ro + i + 1];
                    auto &row = tmp[kind][slo + i];
                    for (int64_t s = a; s < e; ++s) {
                        const uint32_t w = W[s];
                        const int64_t target = tlo + (int64_t)(w & imask);
                        if (target >= n) throw std::invalid_argument(where + ": word target out of range");
                        Word x;
                        x.target = (int32_t)target;
                        x.weight = (uint16_t)(w >> 16);
                        x.delay = (uint16_t)((w >> (ibits + 1)) & dmask);
                        x.type = (uint8_t)((w >> ibits) & 1u);
                        row.push_back(x);
                    }
                }
            }
        }
        for (int k = 0; k < 2; ++k) {
            start_[k].assign(1, 0);
            for (auto &row : tmp[k]) {
                words_[k].insert(words_[k].end(), row.begin(), row.end());
                start_[k].push_back((int64_t)words_[k].size());
            }
        }
        v_.assign(n, 0);
        i_off_.assign(n, 0);
        v_res_.assign(n, 0);
        alive_.assign(n, 1);
        reset_state();
    }

    void reset(py::array_t<int32_t, py::array::c_style | py::array::forcecast> v_init,
               py::array_t<int32_t, py::array::c_style | py::array::forcecast> i_offset,
               py::array_t<int32_t, py::array::c_style | py::array::forcecast> v_reset,
               py::array_t<uint8_t, py::array::c_style | py::array::forcecast> alive) {
        lsm::GuardedCall use(guard_, WHAT);
        auto v = vec<int32_t>(v_init, "v_init");
        auto io = vec<int32_t>(i_offset, "i_offset");
        auto vr = vec<int32_t>(v_reset, "v_reset");
        auto al = vec<uint8_t>(alive, "alive");
        v_ = std::move(v);
        i_off_ = std::move(io);
        v_res_ = std::move(vr);
        alive_ = std::move(al);
        reset_state();
        guard_.owner = std::this_thread::get_id();
    }

    // one tick; inputs: source indices firing now (-1 ignored); current: (n,) raw currents
    void tick_raw(const int64_t *inputs, int64_t n_in, const int32_t *cur, uint8_t *spk) {
        const int64_t n = n_;
        const uint32_t mask = (uint32_t)(slots_ - 1);
        const uint32_t slot = (uint32_t)t_ & mask;
        // 1. ring buffers -> synaptic currents
        for (int ty = 0; ty < 2; ++ty) {
            uint16_t *rb = ring_.data() + ((size_t)ty * slots_ + slot) * n;
            int32_t *is = isyn_[ty].data();
            const uint32_t *ini = init_[ty].data();
            for (int64_t i = 0; i < n; ++i) {
                const uint32_t v = rb[i];
                if (v > 0) {
                    const int64_t in = (int64_t)(int32_t)(v << shift_[ty]);
                    const int64_t add = (in * (int64_t)ini[i]) >> 32;
                    is[i] = add_counted(is[i], add, i);
                }
                rb[i] = 0;
            }
        }
        // 2. neuron update
        spikes_.clear();
        for (int64_t i = 0; i < n; ++i) {
            spk[i] = 0;
            if (!alive_[i]) continue;
            if (timer_[i] <= 0) {
                int32_t I = add_counted(isyn_[0][i], -(int64_t)isyn_[1][i], i);
                I = add_counted(I, i_off_[i], i);
                I = add_counted(I, cur[i], i);
                const int32_t m1 = mul_counted(I, r_[i], i);
                const int32_t alpha = add_counted(m1, v_rest_[i], i);
                const int32_t diff = add_counted(alpha, -(int64_t)v_[i], i);
                const int32_t m2 = mul_counted(exp_tc_[i], diff, i);
                v_[i] = add_counted(alpha, -(int64_t)m2, i);
            } else {
                timer_[i] -= 1;
            }
            if (v_[i] >= v_thresh_[i]) {
                v_[i] = v_res_[i];
                timer_[i] = t_refract_[i];
                spk[i] = 1;
                spikes_.push_back((int32_t)i);
                nspk_[i] += 1;
            }
            for (int ty = 0; ty < 2; ++ty)
                isyn_[ty][i] = (int32_t)(((int64_t)isyn_[ty][i] * (int64_t)decay_[ty][i]) >> 32);
        }
        // 3. delivery: this tick's spikes (ascending), then the input source spikes (ascending, once each;
        // checked by the callers: -1 <= u < n_inputs)
        for (int32_t p : spikes_) deliver(0, p, mask);
        in_buf_.assign(inputs, inputs + n_in);
        std::sort(in_buf_.begin(), in_buf_.end());
        int64_t last = -1;
        for (int64_t u : in_buf_) {
            if (u < 0 || u == last) continue;
            deliver(1, u, mask);
            last = u;
        }
        ++t_;
    }

    // every input index a source index or negative (ignored), before a tick changes any state
    void check_inputs(const int64_t *in, int64_t count) const {
        for (int64_t i = 0; i < count; ++i)
            if (in[i] >= n_inputs_)
                throw std::invalid_argument("input index " + std::to_string(in[i]) + " is out of range; allowed < " +
                                            std::to_string(n_inputs_) + " (negative = none)");
    }

    py::array_t<uint8_t> tick(py::array_t<int64_t, py::array::c_style | py::array::forcecast> inputs,
                              py::array_t<int32_t, py::array::c_style | py::array::forcecast> current) {
        lsm::GuardedCall use(guard_, WHAT);
        guard_.check_owner(WHAT);
        if (current.size() != n_) throw std::invalid_argument("current must have n elements");
        check_inputs(inputs.data(), inputs.size());
        py::array_t<uint8_t> out(n_);
        tick_raw(inputs.data(), inputs.size(), current.data(), out.mutable_data());
        return out;
    }

    py::tuple run(py::array_t<int64_t, py::array::c_style | py::array::forcecast> inputs,
                  py::array_t<int32_t, py::array::c_style | py::array::forcecast> currents, bool record_v) {
        lsm::GuardedCall use(guard_, WHAT);
        guard_.check_owner(WHAT);
        if (inputs.ndim() != 2 || currents.ndim() != 2 || currents.shape(0) != inputs.shape(0) ||
            currents.shape(1) != n_)
            throw std::invalid_argument("inputs must be (T, G) and currents (T, n)");
        const int64_t T = inputs.shape(0), G = inputs.shape(1);
        check_inputs(inputs.data(), inputs.size());
        py::array_t<uint8_t> spk({T, n_});
        py::array_t<int32_t> vv(record_v ? std::vector<py::ssize_t>{(py::ssize_t)T, (py::ssize_t)n_}
                                         : std::vector<py::ssize_t>{0, (py::ssize_t)n_});
        const int64_t *in = inputs.data();
        const int32_t *cu = currents.data();
        uint8_t *s = spk.mutable_data();
        int32_t *v = vv.mutable_data();
        {
            py::gil_scoped_release rel;
            for (int64_t k = 0; k < T; ++k) {
                tick_raw(in + k * G, G, cu + k * n_, s + k * n_);
                if (record_v) std::copy(v_.begin(), v_.end(), v + k * n_);
            }
        }
        return py::make_tuple(spk, vv);
    }

    py::dict counters() {
        lsm::GuardedCall use(guard_, WHAT);
        std::vector<int64_t> sat(n_cores_, 0), wr(n_cores_, 0), sp(n_cores_, 0);
        for (int64_t i = 0; i < n_; ++i) {
            sat[i / npc_] += sat_[i];
            wr[i / npc_] += wraps_[i];
            sp[i / npc_] += nspk_[i];
        }
        py::dict d;
        d["saturations"] = py::array_t<int64_t>(sat.size(), sat.data());
        d["wraps"] = py::array_t<int64_t>(wr.size(), wr.data());
        d["spikes"] = py::array_t<int64_t>(sp.size(), sp.data());
        return d;
    }

    py::dict state() {
        lsm::GuardedCall use(guard_, WHAT);
        py::dict d;
        d["v"] = py::array_t<int32_t>(v_.size(), v_.data());
        d["isyn_exc"] = py::array_t<int32_t>(n_, isyn_[0].data());
        d["isyn_inh"] = py::array_t<int32_t>(n_, isyn_[1].data());
        d["timer"] = py::array_t<int32_t>(n_, timer_.data());
        d["ring"] = py::array_t<uint16_t>(ring_.size(), ring_.data());
        d["t"] = t_;
        return d;
    }

   private:
    static constexpr const char *WHAT = "this SpinCore (a SpiNNaker emulator core)";
    static constexpr int64_t MAX_N = int64_t(1) << 24;          // neurons or input sources
    static constexpr int64_t MAX_SLOTS = int64_t(1) << 16;      // delay slots (the word's delay field has < 16 bits)
    static constexpr int64_t MAX_RING = int64_t(1) << 30;       // ring-buffer entries (uint16)
    static constexpr int64_t MAX_WORDS = int64_t(1) << 26;  // decoded synaptic words (12 bytes each; a description
                                                            // array holds at most 2**26 words, 256 MiB)

    template <typename T>
    std::vector<T> vec(py::handle h, const char *name) const {
        auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(h);
        if (!a || a.ndim() != 1 || a.shape(0) != n_)
            throw std::invalid_argument(std::string(name) + " must be shaped (" + std::to_string(n_) + ",)");
        return std::vector<T>(a.data(), a.data() + n_);
    }

    void reset_state() {
        for (int k = 0; k < 2; ++k) isyn_[k].assign(n_, 0);
        timer_.assign(n_, 0);
        ring_.assign((size_t)2 * slots_ * n_, 0);
        sat_.assign(n_, 0);
        wraps_.assign(n_, 0);
        nspk_.assign(n_, 0);
        t_ = 0;
    }

    inline int32_t add_counted(int64_t a, int64_t b, int64_t i) {
        const int64_t s = a + b;
        const int32_t w = wrap32(s);
        if ((int64_t)w != s) wraps_[i] += 1;
        return w;
    }

    inline int32_t mul_counted(int32_t a, int32_t b, int64_t i) {
        const int64_t p = ((int64_t)a * (int64_t)b) >> 15;
        const int32_t w = wrap32(p);
        if ((int64_t)w != p) wraps_[i] += 1;
        return w;
    }

    inline void deliver(int kind, int64_t src, uint32_t mask) {
        const Word *w = words_[kind].data();
        const int64_t a = start_[kind][src], e = start_[kind][src + 1];
        for (int64_t s = a; s < e; ++s) {
            const Word &x = w[s];
            const uint32_t slot = ((uint32_t)t_ + x.delay) & mask;
            uint16_t &rb = ring_[((size_t)x.type * slots_ + slot) * n_ + x.target];
            uint32_t acc = (uint32_t)rb + x.weight;
            if (acc > 0xFFFFu) {
                acc = 0xFFFFu;
                sat_[x.target] += 1;
            }
            rb = (uint16_t)acc;
        }
    }

    int64_t n_, npc_, n_inputs_, slots_;
    int ibits_, dbits_;
    int shift_[2];
    int64_t n_cores_ = 1;
    std::vector<int32_t> r_, exp_tc_, v_rest_, v_thresh_, t_refract_;
    std::vector<uint32_t> decay_[2], init_[2];
    std::vector<Word> words_[2];
    std::vector<int64_t> start_[2];
    std::vector<int32_t> v_, i_off_, v_res_, timer_, isyn_[2];
    std::vector<uint8_t> alive_;
    std::vector<uint16_t> ring_;
    std::vector<int64_t> sat_, wraps_, nspk_;
    std::vector<int32_t> spikes_;
    std::vector<int64_t> in_buf_;
    uint32_t t_ = 0;
    lsm::ThreadGuard guard_;
};

}  // namespace

void register_spinnaker(py::module_ &m) {
    py::class_<SpinCore>(m, "SpinCore", "SpiNNaker IF_curr_exp integer core (see spinnaker/emulator.py)")
        .def(py::init<int64_t, int64_t, int64_t, py::array_t<int32_t>, py::array_t<int32_t>, py::array_t<int32_t>,
                      py::array_t<int32_t>, py::array_t<int32_t>, py::array_t<uint32_t>, py::array_t<uint32_t>,
                      py::array_t<uint32_t>, py::array_t<uint32_t>, int, int, int64_t, int, int, py::list>())
        .def("reset", &SpinCore::reset, "start a trial: raw v_init, i_offset, v_reset (int32) and alive (uint8)")
        .def("tick", &SpinCore::tick, "one tick: input source indices firing now, (n,) raw currents -> spikes")
        .def("run", &SpinCore::run, "T ticks: (T, G) inputs, (T, n) currents, record_v -> (spikes, v)")
        .def("counters", &SpinCore::counters, "per core: saturations, wraps, spikes")
        .def("state", &SpinCore::state, "raw state: v, isyn_exc, isyn_inh, timer, ring, t");
}
