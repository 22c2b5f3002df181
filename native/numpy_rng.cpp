// numpy's default_rng(seed).uniform(lo, hi, n), bit for bit, for the per-trial constants (initial
// membrane potentials etc., lsmarm.liquid.trial_constants): drawing them through numpy costs about 20 us
// per trial (creating the SeedSequence and PCG64 objects), which is 1-2 % of a 1000-step trial. The
// algorithms are numpy's (numpy/random/bit_generator.pyx: SeedSequence; numpy/random/src/pcg64:
// PCG64 = 128-bit LCG with XSL-RR output; distributions.c: uniform = lo + (hi - lo) * next_double);
// tests compare every value with numpy's for many seeds.
#include <cstdint>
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

}  // namespace lsm
