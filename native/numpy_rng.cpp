// numpy's default_rng(seed).uniform(lo, hi, n), bit for bit, for the per-trial constants (initial
// membrane potentials etc., lsmarm.liquid.trial_constants): drawing them through numpy costs about 20 us
// per trial (creating the SeedSequence and PCG64 objects), which is 1-2 % of a 1000-step trial. The
// algorithms are numpy's (numpy/random/bit_generator.pyx: SeedSequence; numpy/random/src/pcg64:
// PCG64 = 128-bit LCG with XSL-RR output; distributions.c: uniform = lo + (hi - lo) * next_double);
// tests compare every value with numpy's for many seeds.
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "lsm.hpp"

namespace lsm {

namespace {

constexpr uint32_t INIT_A = 0x43b0d7e5u, MULT_A = 0x931e8875u, INIT_B = 0x8b51f9ddu, MULT_B = 0x58f38dedu,
                   MIX_MULT_L = 0xca01f9ddu, MIX_MULT_R = 0x4973f715u;
constexpr int XSHIFT = 16, POOL = 4;

inline uint32_t hashmix(uint32_t value, uint32_t &hc) {
    value ^= hc;
    hc *= MULT_A;
    value *= hc;
    value ^= value >> XSHIFT;
    return value;
}

inline uint32_t mix(uint32_t x, uint32_t y) {
    uint32_t r = MIX_MULT_L * x - MIX_MULT_R * y;
    r ^= r >> XSHIFT;
    return r;
}

// SeedSequence(seed).generate_state(4, uint64), as (s_hi, s_lo, inc_hi, inc_lo)
void seed_state(uint64_t seed, uint64_t out[4]) {
    uint32_t ent[2];
    int ne = 0;
    if (seed == 0) ent[ne++] = 0;
    for (uint64_t s = seed; s > 0; s >>= 32) ent[ne++] = (uint32_t)s;
    uint32_t pool[POOL];
    uint32_t hc = INIT_A;
    for (int i = 0; i < POOL; ++i) pool[i] = hashmix(i < ne ? ent[i] : 0u, hc);
    for (int s = 0; s < POOL; ++s)
        for (int d = 0; d < POOL; ++d)
            if (s != d) pool[d] = mix(pool[d], hashmix(pool[s], hc));
    // (entropy words past the pool size: none for a 64-bit seed)
    uint32_t w[8];
    uint32_t hb = INIT_B;
    for (int i = 0; i < 8; ++i) {
        uint32_t v = pool[i % POOL];
        v ^= hb;
        hb *= MULT_B;
        v *= hb;
        v ^= v >> XSHIFT;
        w[i] = v;
    }
    for (int i = 0; i < 4; ++i) out[i] = (uint64_t)w[2 * i] | (uint64_t)w[2 * i + 1] << 32;  // little-endian pairs
}

const __uint128_t PCG_MULT = (__uint128_t)2549297995355413924ULL << 64 | 4865540595714422341ULL;

}  // namespace

void numpy_uniforms(uint64_t seed, const double *lo, const double *hi, int64_t k, int64_t n, double *out) {
    uint64_t st[4];
    seed_state(seed, st);
    const __uint128_t initstate = (__uint128_t)st[0] << 64 | st[1], initseq = (__uint128_t)st[2] << 64 | st[3];
    const __uint128_t inc = initseq << 1 | 1;
    __uint128_t state = 0;
    state = state * PCG_MULT + inc;
    state += initstate;
    state = state * PCG_MULT + inc;
    for (int64_t j = 0; j < k; ++j) {
        const double low = lo[j], range = hi[j] - lo[j];
        for (int64_t i = 0; i < n; ++i) {
            state = state * PCG_MULT + inc;
            const uint64_t x = (uint64_t)(state >> 64) ^ (uint64_t)state;
            const unsigned rot = (unsigned)(state >> 122);
            const uint64_t r = (x >> rot) | (x << ((64u - rot) & 63u));
            out[j * n + i] = low + range * ((double)(r >> 11) * (1.0 / 9007199254740992.0));
        }
    }
}

namespace {

inline uint64_t pcg_out(__uint128_t state) {
    const uint64_t x = (uint64_t)(state >> 64) ^ (uint64_t)state;
    const unsigned rot = (unsigned)(state >> 122);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

// the state delta steps after `state` (the LCG jump by squaring, as PCG's pcg_advance)
__uint128_t pcg_advance(__uint128_t state, __uint128_t inc, uint64_t delta) {
    __uint128_t acc_mult = 1, acc_plus = 0, cur_mult = PCG_MULT, cur_plus = inc;
    while (delta > 0) {
        if (delta & 1) {
            acc_mult *= cur_mult;
            acc_plus = acc_plus * cur_mult + cur_plus;
        }
        cur_plus = (cur_mult + 1) * cur_plus;
        cur_mult *= cur_mult;
        delta >>= 1;
    }
    return acc_mult * state + acc_plus;
}

// PCG64's outputs in order, made four streams at a time (lane j holds every fourth state from step j + 1, each
// advanced by four steps at once: independent multiplies instead of one dependent chain)
class PcgWords {
   public:
    PcgWords(__uint128_t s0, __uint128_t inc) : s0_(s0), inc_(inc) {
        __uint128_t st = s0;
        for (int j = 0; j < LANES; ++j) {
            st = st * PCG_MULT + inc;
            lane_[j] = st;
        }
        m4_ = 1;
        c4_ = 0;
        for (int j = 0; j < LANES; ++j) {  // x -> M x + inc, four times
            c4_ = c4_ * PCG_MULT + inc;
            m4_ *= PCG_MULT;
        }
    }
    inline uint64_t next() {
        if (__builtin_expect(pos_ == BUF, 0)) refill();
        ++used_;
        return buf_[pos_++];
    }
    inline double next_double() { return (double)(next() >> 11) * (1.0 / 9007199254740992.0); }
    __uint128_t state() const { return pcg_advance(s0_, inc_, used_); }

   private:
    static constexpr int LANES = 4, BUF = 1024;
    void refill() {
        for (int i = 0; i < BUF; i += LANES)
            for (int j = 0; j < LANES; ++j) {
                buf_[i + j] = pcg_out(lane_[j]);
                lane_[j] = lane_[j] * m4_ + c4_;
            }
        pos_ = 0;
    }
    __uint128_t s0_, inc_, lane_[LANES], m4_, c4_;
    uint64_t buf_[BUF];
    int pos_ = BUF;
    uint64_t used_ = 0;
};

constexpr double ZIG_NOR_R = 3.6541528853610088, ZIG_NOR_INV_R = 0.27366123732975828;

}  // namespace

// numpy's random_standard_normal (numpy/random/src/distributions/distributions.c, the 256-layer ziggurat), one
// draw per value in order
struct NormalStream::Impl {
    PcgWords w;
    ZigTables z;
    Impl(__uint128_t s, __uint128_t inc, const ZigTables &t) : w(s, inc), z(t) {}
};

NormalStream::NormalStream(__uint128_t state, __uint128_t inc, const ZigTables &z) : p_(new Impl(state, inc, z)) {}
NormalStream::~NormalStream() = default;
__uint128_t NormalStream::state() const { return p_->w.state(); }

void NormalStream::fill(double *out, int64_t n) {
    PcgWords &w = p_->w;
    const ZigTables &z = p_->z;
    for (int64_t i = 0; i < n; ++i) {
        double x;
        for (;;) {
            uint64_t r = w.next();
            const int idx = (int)(r & 0xff);
            r >>= 8;
            const uint64_t rabs = (r >> 1) & 0x000fffffffffffffULL;
            x = (double)rabs * z.wi[idx];
            uint64_t bits;  // negated when the sign bit is set, without a branch on a coin flip
            __builtin_memcpy(&bits, &x, 8);
            bits ^= (r & 1) << 63;
            __builtin_memcpy(&x, &bits, 8);
            if (__builtin_expect(rabs < z.ki[idx], 1)) break;
            if (idx == 0) {
                for (;;) {
                    const double xx = -ZIG_NOR_INV_R * std::log1p(-w.next_double());
                    const double yy = -std::log1p(-w.next_double());
                    if (yy + yy > xx * xx) {
                        x = ((rabs >> 8) & 0x1) ? -(ZIG_NOR_R + xx) : ZIG_NOR_R + xx;
                        break;
                    }
                }
                break;
            }
            if (((z.fi[idx - 1] - z.fi[idx]) * w.next_double() + z.fi[idx]) < std::exp(-0.5 * x * x)) break;
        }
        out[i] = x;
    }
}

}  // namespace lsm
