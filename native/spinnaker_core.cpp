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

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "guard.hpp"
#include "loop_py.hpp"
#include "lsm.hpp"

namespace py = pybind11;

namespace {

inline int32_t wrap32(int64_t x) { return (int32_t)(uint32_t)(uint64_t)x; }

// The neuron update of SpinCore::tick_raw for neurons [0, n8) (n8 a multiple of 8), 8 per AVX2 vector:
// the same int32 results, wrap counts, spikes and spike order as the scalar loop. An int32 add or subtract
// wraps exactly when the int64 sum does not fit in int32 (the sign test below, also for -INT32_MIN); a
// s16.15 product p = (int64 a b) >> 15 wraps when p lies outside [-2^46, 2^46) before the shift; the
// synaptic decay (int64 isyn * uint32 d) >> 32 is the high word of the unsigned product minus d where
// isyn < 0. A dead neuron keeps every value (its spike byte 0), as in the scalar loop.
struct SpinArrays {
    int32_t *v, *tm, *is0, *is1;
    const int32_t *ioff, *rr, *vrest, *etc, *vth, *vres, *tref, *cur;
    const uint32_t *dc0, *dc1;
    const uint8_t *al;
    int64_t *wr, *ns;
    uint8_t *spk;
    int32_t *sl;
};

__attribute__((target("avx2"))) static inline __m256i ovf_add(__m256i a, __m256i b, __m256i s) {
    return _mm256_srli_epi32(_mm256_andnot_si256(_mm256_xor_si256(a, b), _mm256_xor_si256(a, s)), 31);
}
__attribute__((target("avx2"))) static inline __m256i ovf_sub(__m256i a, __m256i b, __m256i s) {
    return _mm256_srli_epi32(_mm256_and_si256(_mm256_xor_si256(a, b), _mm256_xor_si256(a, s)), 31);
}
// (int64 a b) >> 15 as int32 lanes (wrapped) and its wrap flags (1 per lane)
__attribute__((target("avx2"))) static inline __m256i mul_s1615(__m256i a, __m256i b, __m256i &wrap) {
    const __m256i HI = _mm256_set1_epi64x((1LL << 46) - 1), LO = _mm256_set1_epi64x(-(1LL << 46));
    const __m256i pe = _mm256_mul_epi32(a, b);
    const __m256i po = _mm256_mul_epi32(_mm256_srli_epi64(a, 32), _mm256_srli_epi64(b, 32));
    const __m256i q = _mm256_blend_epi32(_mm256_srli_epi64(pe, 15), _mm256_slli_epi64(_mm256_srli_epi64(po, 15), 32), 0xAA);
    const __m256i oe = _mm256_or_si256(_mm256_cmpgt_epi64(pe, HI), _mm256_cmpgt_epi64(LO, pe));
    const __m256i oo = _mm256_or_si256(_mm256_cmpgt_epi64(po, HI), _mm256_cmpgt_epi64(LO, po));
    wrap = _mm256_srli_epi32(_mm256_blend_epi32(oe, oo, 0xAA), 31);
    return q;
}
// (int64 a * uint32 d) >> 32 as int32 lanes
__attribute__((target("avx2"))) static inline __m256i decay32(__m256i a, __m256i d) {
    const __m256i pe = _mm256_mul_epu32(a, d);
    const __m256i po = _mm256_mul_epu32(_mm256_srli_epi64(a, 32), _mm256_srli_epi64(d, 32));
    const __m256i hi = _mm256_blend_epi32(_mm256_srli_epi64(pe, 32), po, 0xAA);
    return _mm256_sub_epi32(hi, _mm256_and_si256(_mm256_srai_epi32(a, 31), d));
}

// 8 lanes' wrap counts c added to the int64 counters wr[0 .. 8) (wraps are rare: nothing to do mostly)
__attribute__((target("avx2"))) static inline void add_wraps(int64_t *wr, __m256i c) {
    if (_mm256_testz_si256(c, c)) return;
    alignas(32) int32_t cc[8];
    _mm256_store_si256((__m256i *)cc, c);
    for (int q = 0; q < 8; ++q) wr[q] += cc[q];
}

// The ring-buffer transfer of SpinCore::tick_raw for neurons [0, n8), 8 per vector: isyn += (int64 (int32)
// (entry << shift) * uint32 init) >> 32, the wrap counted, the entry cleared (an empty entry adds 0, which
// never wraps, so no test for it)
__attribute__((target("avx2"))) static void spin_ring_avx2(uint16_t *rb, int32_t *is, const uint32_t *ini, int shift,
                                                           int64_t *wr, int64_t n8) {
    const __m128i SH = _mm_cvtsi32_si128(shift);
    for (int64_t i = 0; i < n8; i += 8) {
        const __m256i e = _mm256_sll_epi32(_mm256_cvtepu16_epi32(_mm_loadu_si128((const __m128i *)(rb + i))), SH);
        const __m256i add = decay32(e, _mm256_loadu_si256((const __m256i *)(ini + i)));
        const __m256i a = _mm256_loadu_si256((const __m256i *)(is + i));
        const __m256i r = _mm256_add_epi32(a, add);
        _mm256_storeu_si256((__m256i *)(is + i), r);
        _mm_storeu_si128((__m128i *)(rb + i), _mm_setzero_si128());
        add_wraps(wr + i, ovf_add(a, add, r));
    }
}

__attribute__((target("avx2"))) static int64_t spin_update_avx2(const SpinArrays &A, int64_t n8) {
    const __m256i ONE = _mm256_set1_epi32(1), ZERO = _mm256_setzero_si256();
    int64_t nsp = 0;
    for (int64_t i = 0; i < n8; i += 8) {
        const __m256i alive = _mm256_cmpgt_epi32(_mm256_cvtepu8_epi32(_mm_loadl_epi64((const __m128i *)(A.al + i))), ZERO);
        const __m256i tm = _mm256_loadu_si256((const __m256i *)(A.tm + i));
        const __m256i run = _mm256_and_si256(alive, _mm256_cmpgt_epi32(ONE, tm));  // alive and timer <= 0
        const __m256i is0 = _mm256_loadu_si256((const __m256i *)(A.is0 + i));
        const __m256i is1 = _mm256_loadu_si256((const __m256i *)(A.is1 + i));
        const __m256i v0 = _mm256_loadu_si256((const __m256i *)(A.v + i));
        __m256i c, w;
        const __m256i I1 = _mm256_sub_epi32(is0, is1);
        c = ovf_sub(is0, is1, I1);
        const __m256i io = _mm256_loadu_si256((const __m256i *)(A.ioff + i));
        const __m256i I2 = _mm256_add_epi32(I1, io);
        c = _mm256_add_epi32(c, ovf_add(I1, io, I2));
        const __m256i cu = _mm256_loadu_si256((const __m256i *)(A.cur + i));
        const __m256i I3 = _mm256_add_epi32(I2, cu);
        c = _mm256_add_epi32(c, ovf_add(I2, cu, I3));
        const __m256i m1 = mul_s1615(I3, _mm256_loadu_si256((const __m256i *)(A.rr + i)), w);
        c = _mm256_add_epi32(c, w);
        const __m256i vr = _mm256_loadu_si256((const __m256i *)(A.vrest + i));
        const __m256i alpha = _mm256_add_epi32(m1, vr);
        c = _mm256_add_epi32(c, ovf_add(m1, vr, alpha));
        const __m256i diff = _mm256_sub_epi32(alpha, v0);
        c = _mm256_add_epi32(c, ovf_sub(alpha, v0, diff));
        const __m256i m2 = mul_s1615(_mm256_loadu_si256((const __m256i *)(A.etc + i)), diff, w);
        c = _mm256_add_epi32(c, w);
        const __m256i vn = _mm256_sub_epi32(alpha, m2);
        c = _mm256_and_si256(_mm256_add_epi32(c, ovf_sub(alpha, m2, vn)), run);
        __m256i v = _mm256_blendv_epi8(v0, vn, run);
        // held (alive, timer > 0): timer - 1
        __m256i t = _mm256_sub_epi32(tm, _mm256_and_si256(_mm256_andnot_si256(run, alive), ONE));
        add_wraps(A.wr + i, c);
        const __m256i vth = _mm256_loadu_si256((const __m256i *)(A.vth + i));
        const __m256i sp = _mm256_andnot_si256(_mm256_cmpgt_epi32(vth, v), alive);  // alive and v >= v_thresh
        v = _mm256_blendv_epi8(v, _mm256_loadu_si256((const __m256i *)(A.vres + i)), sp);
        t = _mm256_blendv_epi8(t, _mm256_loadu_si256((const __m256i *)(A.tref + i)), sp);
        _mm256_storeu_si256((__m256i *)(A.v + i), v);
        _mm256_storeu_si256((__m256i *)(A.tm + i), t);
        unsigned m = (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(sp));
        __builtin_memcpy(A.spk + i, &lsm::SPIKE_BYTES.b[m], 8);
        while (m) {
            const int q = __builtin_ctz(m);
            A.sl[nsp++] = (int32_t)(i + q);
            A.ns[i + q] += 1;
            m &= m - 1;
        }
        const __m256i d0 = decay32(is0, _mm256_loadu_si256((const __m256i *)(A.dc0 + i)));
        const __m256i d1 = decay32(is1, _mm256_loadu_si256((const __m256i *)(A.dc1 + i)));
        _mm256_storeu_si256((__m256i *)(A.is0 + i), _mm256_blendv_epi8(is0, d0, alive));
        _mm256_storeu_si256((__m256i *)(A.is1 + i), _mm256_blendv_epi8(is1, d1, alive));
    }
    return nsp;
}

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
        // 1. ring buffers -> synaptic currents (AVX2: whole vectors of 8 neurons in spin_ring_avx2)
        const int64_t n8 = (lsm::isa_level() >= 1) ? (n & ~(int64_t)7) : 0;
        for (int ty = 0; ty < 2; ++ty) {
            uint16_t *rb = ring_.data() + ((size_t)ty * slots_ + slot) * n;
            int32_t *is = isyn_[ty].data();
            const uint32_t *ini = init_[ty].data();
            if (n8) spin_ring_avx2(rb, is, ini, shift_[ty], wraps_.data(), n8);
            for (int64_t i = n8; i < n; ++i) {
                const uint32_t v = rb[i];
                if (v > 0) {
                    const int64_t in = (int64_t)(int32_t)(v << shift_[ty]);
                    const int64_t add = (in * (int64_t)ini[i]) >> 32;
                    is[i] = add_counted(is[i], add, i);
                }
                rb[i] = 0;
            }
        }
        // 2. neuron update (AVX2: the neurons in whole vectors of 8, spin_update_avx2; the rest here)
        int64_t i0 = 0;
        if (n8) {
            i0 = n8;
            spikes_.resize((size_t)i0);
            const SpinArrays A{v_.data(), timer_.data(), isyn_[0].data(), isyn_[1].data(), i_off_.data(), r_.data(),
                               v_rest_.data(), exp_tc_.data(), v_thresh_.data(), v_res_.data(), t_refract_.data(), cur,
                               decay_[0].data(), decay_[1].data(), alive_.data(), wraps_.data(), nspk_.data(), spk,
                               spikes_.data()};
            spikes_.resize((size_t)spin_update_avx2(A, i0));
        } else {
            spikes_.clear();
        }
        for (int64_t i = i0; i < n; ++i) {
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

    int64_t size() const { return n_; }
    int64_t n_inputs() const { return n_inputs_; }
    lsm::ThreadGuard &guard() { return guard_; }
    static constexpr const char *WHAT = "this SpinCore (a SpiNNaker emulator core)";

   private:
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

// One liquid of the emulator's closed loop (SpinnakerBackend.closed_loop, spinnaker/emulator.py): the core,
// the trial's raw currents, the host link and the float64 membrane filter of lsmarm.readout.MembraneFilter
// (x = x * e + heard spike). Step k: the inputs computed at step max(0, k - latency) are sent (the host
// latency), those with in_drop[k] set are lost (counted when they were inputs), the core ticks, its spikes
// row is recorded, the spikes with out_drop[k] set are lost on the way to the host (counted), the rest feed
// the filter.
struct SpinLiquid final : lsm::LoopLiquid {
    SpinCore *core;
    const int32_t *cur;               // (steps, n)
    int64_t n, G, latency;
    double e;
    int64_t row;                        // the stride of in_drop and inputs between steps (L x G)
    const uint8_t *in_drop = nullptr;   // this liquid's G entries of (steps, L, G), or null
    const uint8_t *out_drop = nullptr;  // (steps, n), or null
    int64_t *inputs = nullptr;          // this liquid's G entries of the (steps, L, G) inputs sent, or null
    std::vector<int64_t> sent;          // (steps, G) the inputs computed per step (for the latency)
    std::vector<int64_t> now;
    std::vector<uint8_t> spk;
    std::vector<double> x;
    int64_t k = 0, lost_in = 0, lost_out = 0;

    SpinLiquid(SpinCore *c, const int32_t *cu, int64_t steps, int64_t g, int64_t lat, double decay, int64_t stride)
        : core(c), cur(cu), n(c->size()), G(g), latency(lat), e(decay), row(stride), sent((size_t)(lat ? steps : 1) * g),
          now(g), spk(c->size()), x(c->size(), 0.0) {}

    int64_t size() const override { return n; }
    const double *read() const override { return x.data(); }

    void advance(const int64_t *active, uint8_t *srow) override {
        const int64_t *a = active;
        if (latency) {
            std::copy(active, active + G, sent.data() + (size_t)k * G);
            a = sent.data() + (size_t)std::max<int64_t>(0, k - latency) * G;
        }
        std::copy(a, a + G, now.data());
        if (in_drop) {
            const uint8_t *d = in_drop + (size_t)k * row;
            for (int64_t g = 0; g < G; ++g)
                if (d[g] && now[g] >= 0) {
                    now[g] = -1;
                    ++lost_in;
                }
        }
        if (inputs) std::copy(now.begin(), now.end(), inputs + (size_t)k * row);
        core->tick_raw(now.data(), G, cur + (size_t)k * n, spk.data());
        if (srow) std::copy(spk.begin(), spk.end(), srow);
        if (out_drop) {
            const uint8_t *d = out_drop + (size_t)k * n;
            for (int64_t i = 0; i < n; ++i)
                if (spk[i] && d[i]) {
                    spk[i] = 0;
                    ++lost_out;
                }
        }
        for (int64_t i = 0; i < n; ++i) x[i] = x[i] * e + (spk[i] ? 1.0 : 0.0);
        ++k;
    }
};

template <class T>
using CArr = py::array_t<T, py::array::c_style | py::array::forcecast>;

using lsm::shape_str;

void need_rows(const py::array &a, int64_t steps, int64_t n, const std::string &name) {
    if (a.ndim() != 2 || a.shape(0) != steps || a.shape(1) != n)
        throw py::value_error(name + " must be shaped (" + std::to_string(steps) + ", " + std::to_string(n) + "), got " + shape_str(a));
}

// The emulator's closed loop in one call: the kernel's host arithmetic (lsm::run_closed_loop) over SpinLiquids
py::tuple spin_closed_loop(py::list cores_in, int mode, CArr<double> grid, std::vector<CArr<double>> coefs,
                           CArr<double> intercepts, CArr<double> bias, CArr<double> range, CArr<double> start,
                           int64_t steps, CArr<bool> alive, std::vector<CArr<int32_t>> currents, double fdecay,
                           int64_t latency, py::object in_drop, py::object out_drop, bool record_outputs,
                           bool record_spikes, bool record_inputs) {
    const int L = (int)py::len(cores_in);
    if (L < 1) throw py::value_error("closed loop needs at least one liquid");
    if (L > 4096) throw py::value_error("closed loop of " + std::to_string(L) + " liquids; allowed at most 4096");
    std::vector<SpinCore *> cores;
    for (int l = 0; l < L; ++l) {
        try {
            cores.push_back(&cores_in[l].cast<SpinCore &>());
        } catch (const py::cast_error &) {
            throw py::value_error("cores[" + std::to_string(l) + "] must be a SpinCore");
        }
    }
    if (grid.ndim() != 2) throw py::value_error("grid must be shaped (J, M)");
    const int64_t G = grid.shape(0);
    std::vector<lsm::LoopShape> shapes;
    for (SpinCore *c : cores) shapes.push_back({c->size(), G, c->n_inputs()});
    const lsm::ClosedLoop cl = lsm::closed_loop_of(mode, grid, coefs, intercepts, bias, range, start, steps, alive, shapes);
    if (!(std::isfinite(fdecay) && fdecay >= 0.0 && fdecay <= 1.0))
        throw py::value_error("fdecay=" + std::to_string(fdecay) + " is out of range; allowed [0, 1]");
    if (latency < 0 || latency > steps) throw py::value_error("latency=" + std::to_string(latency) + " is out of range; allowed [0, steps]");
    if ((int)currents.size() != L) throw py::value_error("currents must hold one (steps, n) array per liquid");
    for (int l = 0; l < L; ++l) need_rows(currents[l], steps, cores[l]->size(), "currents[" + std::to_string(l) + "]");
    CArr<uint8_t> ind;
    std::vector<CArr<uint8_t>> outd;
    const bool has_in = !in_drop.is_none();
    if (has_in) {
        ind = in_drop.cast<CArr<uint8_t>>();
        if (ind.ndim() != 3 || ind.shape(0) != steps || ind.shape(1) != L || ind.shape(2) != G)
            throw py::value_error("in_drop must be shaped (" + std::to_string(steps) + ", " + std::to_string(L) + ", " +
                                  std::to_string(G) + "), got " + shape_str(ind));
    }
    if (!out_drop.is_none()) {
        outd = out_drop.cast<std::vector<CArr<uint8_t>>>();
        if ((int)outd.size() != L) throw py::value_error("out_drop must hold one (steps, n) array per liquid");
        for (int l = 0; l < L; ++l) need_rows(outd[l], steps, cores[l]->size(), "out_drop[" + std::to_string(l) + "]");
    }
    const int nR = cl.mode == lsm::MONOLITHIC ? 1 : L;
    const int J = cl.J;
    lsm::checked_mul(steps + 1, J, int64_t(1) << 40, "steps x outputs");
    py::array_t<double> command({(py::ssize_t)steps + 1, (py::ssize_t)J});
    py::object outputs = py::none(), inputs = py::none(), spikes = py::none();
    double *po = nullptr;
    int64_t *pi = nullptr;
    if (record_outputs) {
        lsm::checked_mul(steps * nR, J, int64_t(1) << 40, "steps x readouts x outputs");
        py::array_t<double> a({(py::ssize_t)steps, (py::ssize_t)nR, (py::ssize_t)J});
        po = a.mutable_data();
        outputs = a;
    }
    if (record_inputs) {
        lsm::checked_mul(steps * L, G, int64_t(1) << 40, "steps x liquids x groups");
        py::array_t<int64_t> a({(py::ssize_t)steps, (py::ssize_t)L, (py::ssize_t)G});
        pi = a.mutable_data();
        inputs = a;
    }
    std::vector<uint8_t *> sp(L, nullptr);
    if (record_spikes) {
        py::list per;
        for (int l = 0; l < L; ++l) {
            lsm::checked_mul(steps, cores[l]->size(), int64_t(1) << 40, "steps x neurons");
            py::array_t<bool> a({(py::ssize_t)steps, (py::ssize_t)cores[l]->size()});
            sp[l] = reinterpret_cast<uint8_t *>(a.mutable_data());
            per.append(a);
        }
        spikes = per;
    }
    // in_drop and the inputs record are (steps, L, G): liquid l reads and writes its G entries of each row
    const int64_t row = (int64_t)L * G;
    std::vector<SpinLiquid> liqs;
    liqs.reserve(L);
    for (int l = 0; l < L; ++l) {
        liqs.emplace_back(cores[l], currents[l].data(), steps, G, latency, fdecay, row);
        if (has_in) liqs[l].in_drop = ind.data() + (size_t)l * G;
        if (pi) liqs[l].inputs = pi + (size_t)l * G;
        if (!outd.empty()) liqs[l].out_drop = outd[l].data();
    }
    std::vector<lsm::LoopLiquid *> ptrs;
    for (auto &q : liqs) ptrs.push_back(&q);
    {
        std::vector<std::unique_ptr<lsm::GuardedCall>> use;
        for (SpinCore *c : cores) {
            use.emplace_back(new lsm::GuardedCall(c->guard(), SpinCore::WHAT));
            c->guard().check_owner(SpinCore::WHAT);
        }
        py::gil_scoped_release rel;
        lsm::run_closed_loop(cl, ptrs, command.mutable_data(), po, sp);
    }
    int64_t lost[2] = {0, 0};
    for (auto &q : liqs) {
        lost[0] += q.lost_in;
        lost[1] += q.lost_out;
    }
    return py::make_tuple(command, outputs, spikes, inputs, py::array_t<int64_t>(2, lost));
}

// spin_noise's conversion for x[0, m4) (m4 a multiple of 4), 4 per AVX2 vector: z = x 32768 rounded half
// to even (the current rounding mode's nearest, as the scalar code's shift and nearbyint; x is finite),
// clipped to int32, current = wrap32(wrap32((stdev z) >> 15) + mean)
__attribute__((target("avx2"))) static void noise_s1615_avx2(const double *x, int64_t m4, int64_t stdev_raw,
                                                             int64_t mean_raw, int32_t *out) {
    const __m256d S = _mm256_set1_pd(32768.0), LO = _mm256_set1_pd(-2147483648.0), HI = _mm256_set1_pd(2147483647.0);
    const __m256i SD = _mm256_set1_epi64x(stdev_raw);
    const __m128i MEAN = _mm_set1_epi32((int32_t)mean_raw);
    const __m256i PICK = _mm256_set_epi32(7, 5, 3, 1, 6, 4, 2, 0);
    for (int64_t i = 0; i < m4; i += 4) {
        const __m256d v = _mm256_min_pd(_mm256_max_pd(_mm256_round_pd(_mm256_mul_pd(_mm256_loadu_pd(x + i), S),
                                                                      _MM_FROUND_CUR_DIRECTION), LO), HI);
        const __m256i z = _mm256_cvtepi32_epi64(_mm256_cvtpd_epi32(v));  // exact: integral, in int32
        // (stdev z) >> 15, its low 32 bits (a logical shift gives the same low bits)
        const __m256i p = _mm256_srli_epi64(_mm256_mul_epi32(SD, z), 15);
        const __m128i lo = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(p, PICK));
        _mm_storeu_si128((__m128i *)(out + i), _mm_add_epi32(lo, MEAN));
    }
}

// numpy's ziggurat tables and a PCG64 state from Python (checked)
lsm::NormalStream normal_stream(uint64_t s_hi, uint64_t s_lo, uint64_t i_hi, uint64_t i_lo, const CArr<uint64_t> &ki,
                                const CArr<double> &wi, const CArr<double> &fi) {
    if (ki.size() != 256 || wi.size() != 256 || fi.size() != 256) throw py::value_error("ki, wi and fi must hold 256 values");
    lsm::ZigTables z;
    std::copy(ki.data(), ki.data() + 256, z.ki);
    std::copy(wi.data(), wi.data() + 256, z.wi);
    std::copy(fi.data(), fi.data() + 256, z.fi);
    return lsm::NormalStream((__uint128_t)s_hi << 64 | s_lo, (__uint128_t)i_hi << 64 | i_lo, z);
}

py::tuple with_state(py::object out, const lsm::NormalStream &g) {
    const __uint128_t st = g.state();
    return py::make_tuple(out, (uint64_t)(st >> 64), (uint64_t)st);
}

// The emulator's PCG64 noise currents (spinnaker/emulator.py, noise_currents): for steps x n standard normals x drawn
// as numpy draws them, z = the s16.15 rounding of x (half to even, clipped to int32), current = mean + mul_k(stdev, z)
// with int32 wraps; the generator's state (hi, lo words of state and inc) -> (currents, new state words)
py::tuple spin_noise(uint64_t s_hi, uint64_t s_lo, uint64_t i_hi, uint64_t i_lo, CArr<uint64_t> ki, CArr<double> wi,
                     CArr<double> fi, int64_t steps, int64_t n, int64_t mean_raw, int64_t stdev_raw) {
    if (steps < 0 || n < 0) throw py::value_error("steps and n must be >= 0");
    lsm::checked_mul(steps, n, int64_t(1) << 34, "steps x n");
    if (mean_raw < INT32_MIN || mean_raw > INT32_MAX || stdev_raw < INT32_MIN || stdev_raw > INT32_MAX)
        throw py::value_error("mean_raw and stdev_raw must be int32 values");
    lsm::NormalStream g = normal_stream(s_hi, s_lo, i_hi, i_lo, ki, wi, fi);
    py::array_t<int32_t> out({(py::ssize_t)steps, (py::ssize_t)n});
    int32_t *o = out.mutable_data();
    {
        py::gil_scoped_release rel;
        constexpr int64_t CHUNK = 4096;
        std::vector<double> x(CHUNK);
        const int64_t total = steps * n;
        for (int64_t a = 0; a < total; a += CHUNK) {
            const int64_t m = std::min(CHUNK, total - a);
            g.fill(x.data(), m);
            const int64_t m4 = lsm::isa_level() >= 1 ? (m & ~(int64_t)3) : 0;
            if (m4) noise_s1615_avx2(x.data(), m4, stdev_raw, mean_raw, o + a);
            for (int64_t i = m4; i < m; ++i) {
                const double sx = x[i] * 32768.0;
                // round half to even: the 1.5 * 2^52 shift for |sx| < 2^51 (exact there), else nearbyint
                double v = std::fabs(sx) < 2251799813685248.0 ? (sx + 6755399441055744.0) - 6755399441055744.0
                                                              : std::nearbyint(sx);
                if (v < -2147483648.0) v = -2147483648.0;
                if (v > 2147483647.0) v = 2147483647.0;
                const int64_t zi = (int64_t)v;
                const int64_t cur = (stdev_raw * zi) >> 15;
                o[a + i] = wrap32((int64_t)wrap32(cur) + mean_raw);
            }
        }
    }
    return with_state(out, g);
}

// numpy Generator(PCG64).standard_normal(n) from the state words (the reference check of spin_noise's draws)
py::tuple spin_normals(uint64_t s_hi, uint64_t s_lo, uint64_t i_hi, uint64_t i_lo, CArr<uint64_t> ki, CArr<double> wi,
                       CArr<double> fi, int64_t n) {
    if (n < 0 || n > (int64_t(1) << 34)) throw py::value_error("n=" + std::to_string(n) + " is out of range; allowed [0, 2**34]");
    lsm::NormalStream g = normal_stream(s_hi, s_lo, i_hi, i_lo, ki, wi, fi);
    py::array_t<double> out(n);
    g.fill(out.mutable_data(), n);
    return with_state(out, g);
}

// spinn_common 7.4.1's mars_kiss64_seed (src/random.c) from a 4-word state (x, y, z, c)
struct Kiss {
    uint32_t x, y, z;
    uint64_t c;
    explicit Kiss(const uint64_t *w) : x((uint32_t)w[0]), y((uint32_t)w[1]), z((uint32_t)w[2]), c(w[3]) {}
    inline uint32_t next() {
        x = 314527869u * x + 1234567u;
        y ^= y << 5;
        y ^= y >> 7;
        y ^= y << 22;
        const unsigned __int128 t = (unsigned __int128)4294584393ull * z + c;
        c = (uint64_t)(t >> 32);
        z = (uint32_t)t;
        return x + y + z;
    }
};

// count outputs of every 4-word state
py::array_t<uint32_t> spin_kiss(CArr<uint64_t> seeds, int64_t count) {
    if (seeds.ndim() != 2 || seeds.shape(1) != 4) throw py::value_error("seeds must be shaped (S, 4), got " + shape_str(seeds));
    if (count < 0 || count > (int64_t(1) << 36)) throw py::value_error("count=" + std::to_string(count) + " is out of range; allowed [0, 2**36]");
    const int64_t S = seeds.shape(0);
    lsm::checked_mul(S, count, int64_t(1) << 36, "seeds x count");
    for (int64_t i = 0; i < S * 4; ++i)
        if (seeds.data()[i] > 0xFFFFFFFFull) throw py::value_error("seeds must be 32-bit words");
    py::array_t<uint32_t> out({(py::ssize_t)S, (py::ssize_t)count});
    const uint64_t *sd = seeds.data();
    uint32_t *o = out.mutable_data();
    {
        py::gil_scoped_release rel;
        for (int64_t s = 0; s < S; ++s) {
            Kiss g(sd + 4 * s);
            uint32_t *row = o + (size_t)s * count;
            for (int64_t i = 0; i < count; ++i) row[i] = g.next();
        }
    }
    return out;
}

// The chip's noise currents of a population (spinnaker/chip_noise.py, core_currents): core c's slice of sizes[c]
// neurons draws from its own mars_kiss64 state, one draw per neuron per tick in neuron order; current =
// mean + mul_k(stdev, table[u >> 16]) kept to its low 32 bits -> (ticks, sum of sizes) int32
py::array_t<int32_t> spin_chip_noise(CArr<uint64_t> seeds, int64_t ticks, std::vector<int64_t> sizes, int64_t mean_raw,
                                     int64_t stdev_raw, CArr<int64_t> table) {
    if (seeds.ndim() != 2 || seeds.shape(1) != 4 || seeds.shape(0) != (py::ssize_t)sizes.size())
        throw py::value_error("seeds must be shaped (cores, 4) with one state per entry of sizes, got " + shape_str(seeds));
    if (table.ndim() != 1 || table.shape(0) != 65536) throw py::value_error("table must hold 65536 values");
    if (ticks < 0) throw py::value_error("ticks=" + std::to_string(ticks) + " is out of range; allowed >= 0");
    if (mean_raw < INT32_MIN || mean_raw > INT32_MAX || stdev_raw < INT32_MIN || stdev_raw > INT32_MAX)
        throw py::value_error("mean_raw and stdev_raw must be int32 values");
    int64_t N = 0;
    for (int64_t n : sizes) {
        if (n < 0) throw py::value_error("sizes must be >= 0");
        N += n;
    }
    lsm::checked_mul(ticks, N, int64_t(1) << 34, "ticks x neurons");
    for (int64_t i = 0; i < seeds.size(); ++i)
        if (seeds.data()[i] > 0xFFFFFFFFull) throw py::value_error("seeds must be 32-bit words");
    const int64_t *tab = table.data();
    for (int64_t i = 0; i < 65536; ++i)
        if (tab[i] < INT32_MIN || tab[i] > INT32_MAX) throw py::value_error("table values must be int32");
    py::array_t<int32_t> out({(py::ssize_t)ticks, (py::ssize_t)N});
    int32_t *o = out.mutable_data();
    const uint64_t *sd = seeds.data();
    {
        py::gil_scoped_release rel;
        int64_t col = 0;
        for (size_t c = 0; c < sizes.size(); ++c) {
            const int64_t n = sizes[c];
            Kiss g(sd + 4 * c);
            for (int64_t k = 0; k < ticks; ++k) {
                int32_t *row = o + (size_t)k * N + col;
                for (int64_t i = 0; i < n; ++i) row[i] = wrap32(((stdev_raw * tab[g.next() >> 16]) >> 15) + mean_raw);
            }
            col += n;
        }
    }
    return out;
}

// Host float -> s16.15 for values already on the s16.15 grid (spinnaker/description.py, to_s1615's exact case):
// raw = x * 2^15 when every x * 2^15 is an integer of int32's range, in one pass; None when any is not (NaN,
// out of range, off the grid: the caller's general rounding then decides, or names the bad value)
py::object spin_grid_s1615(py::array_t<double, py::array::c_style> values) {
    std::vector<py::ssize_t> shape(values.shape(), values.shape() + values.ndim());
    py::array_t<int32_t> out(shape);
    const double *x = values.data();
    int32_t *o = out.mutable_data();
    const py::ssize_t n = values.size();
    int bad = 0;
    {
        py::gil_scoped_release rel;
        for (py::ssize_t i = 0; i < n; ++i) {  // (branch-free: the compiler vectorises it)
            const double s = x[i] * 32768.0;   // exact (a power of two)
            const bool in = (s >= -2147483648.0) & (s <= 2147483647.0);  // (a NaN fails both)
            const double c = in ? s : 0.0;
            const int32_t r = (int32_t)c;  // truncation; on the grid it is c itself
            bad |= (!in) | ((double)r != c);
            o[i] = r;
        }
    }
    if (bad) return py::none();
    return std::move(out);
}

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
    m.def("spin_noise", &spin_noise,
          "the emulator's PCG64 noise currents: PCG64 state and inc words, numpy's ziggurat tables, steps, n, mean_raw, "
          "stdev_raw -> ((steps, n) int32, state hi, state lo)",
          py::arg("state_hi"), py::arg("state_lo"), py::arg("inc_hi"), py::arg("inc_lo"), py::arg("ki"), py::arg("wi"),
          py::arg("fi"), py::arg("steps"), py::arg("n"), py::arg("mean_raw"), py::arg("stdev_raw"));
    m.def("spin_normals", &spin_normals, "numpy's standard_normal(n) from PCG64 state words -> (draws, state hi, lo)",
          py::arg("state_hi"), py::arg("state_lo"), py::arg("inc_hi"), py::arg("inc_lo"), py::arg("ki"), py::arg("wi"),
          py::arg("fi"), py::arg("n"));
    m.def("spin_chip_noise", &spin_chip_noise,
          "the chip's noise currents: per core a mars_kiss64 state, ticks, sizes, mean_raw, stdev_raw, the 65536-entry "
          "inverse-CDF table -> (ticks, sum of sizes) int32",
          py::arg("seeds"), py::arg("ticks"), py::arg("sizes"), py::arg("mean_raw"), py::arg("stdev_raw"), py::arg("table"));
    m.def("spin_kiss", &spin_kiss, "mars_kiss64_seed outputs: (S, 4) states (x, y, z, c), count -> (S, count) uint32",
          py::arg("seeds"), py::arg("count"));
    m.def("spin_grid_s1615", &spin_grid_s1615,
          "float64 values on the s16.15 grid -> their raw int32 (the same shape), or None when any is off the grid, "
          "out of range or NaN", py::arg("values"));
    m.def("spin_closed_loop", &spin_closed_loop,
          "the emulator's closed loop: SpinCores (reset), the host arithmetic of lsm_closed_loop, the host link "
          "(latency, dropped inputs and spikes) -> (command, outputs, spikes, inputs, lost)",
          py::arg("cores"), py::arg("mode"), py::arg("grid"), py::arg("coefs"), py::arg("intercepts"), py::arg("bias"),
          py::arg("range"), py::arg("start"), py::arg("steps"), py::arg("column_alive"), py::arg("currents"),
          py::arg("fdecay"), py::arg("latency") = 0, py::arg("in_drop") = py::none(), py::arg("out_drop") = py::none(),
          py::arg("record_outputs") = false, py::arg("record_spikes") = false, py::arg("record_inputs") = false);
}
