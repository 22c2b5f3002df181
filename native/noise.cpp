// The kernel's Gaussian noise and reset draws (see the counter-based scheme in lsm.hpp): a 256-layer
// ziggurat on 32-bit draws, two draws per wyrand word. The AVX-512 version works on 16 draws per
// wyrand vector (two 8-lane gathers of (k, w) pairs); the draws that miss the fast test (1.5 %) are collected
// branch-free and finished at the end of the row, 8 lanes refilled as they finish. Every path
// computes the same integers and the same float32 / float64 operations, hence the same bits as the
// scalar code. The AVX2 version draws 8 per vector of 4 wyrand words, fetches the (k, w) pairs by two
// 4-lane 64-bit gathers (fewer gathered elements than two 8-lane 32-bit gathers of w and k: -9 % on the
// fast path), lists the draws that miss the fast test with a table-driven register compress and
// finishes them with the scalar gauss_slow: 600 x 1000 draws in 1.1 ms against 1.4 ms for the scalar code on
// a loaded 2-core AMD EPYC (Zen 3); the fast path alone 0.75 ms.
//
// Measured (600 x 1000 draws, one core): 0.45 ms against 0.69 ms for the 64-bit-per-draw ziggurat
// before it (fast path 0.35, slow path 0.10). A 128-layer table held in 16 zmm registers (permutes
// instead of gathers) made the fast path no faster (0.365) and doubled the slow draws (2.8 %): 0.53.
// SplitMix64 words (two 64-bit multiplies, fewer vector operations than wyrand's 128-bit product)
// made the fast path no faster either and lengthened the slow path's dependency chain. The fast
// path is bound by the vector ports (about 45 port-0/5 operations per 16 draws, half of them
// wyrand's product); collecting the slow draws' positions as 32-bit lanes (one compress per 16 draws
// instead of two 64-bit ones and their widening) took 10 % off the noise and 3-4 % off whole trials.
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "lsm.hpp"

namespace lsm {

static double zf(double x) { return std::exp(-0.5 * x * x); }

// 256 layers of area V (Marsaglia & Tsang 2000); layer 0 is the base strip plus the tail beyond R
Ziggurat::Ziggurat() {
    static_assert(ZIG_LAYERS == 256, "R and V are the 256-layer constants");
    const double R = 3.6541528853610088, V = 4.92867323399e-3;
    r = R;
    x[0] = V / zf(R);
    x[1] = R;
    for (int i = 1; i < ZIG_LAYERS - 1; ++i) x[i + 1] = std::sqrt(-2.0 * std::log(V / x[i] + zf(x[i])));
    x[ZIG_LAYERS] = 0.0;
    for (int i = 0; i <= ZIG_LAYERS; ++i) f[i] = zf(x[i]);
    f[ZIG_LAYERS] = 1.0;
    for (int i = 0; i < ZIG_LAYERS; ++i) {
        w[i] = (float)std::ldexp(x[i], -(32 - ZIG_SHIFT));
        // the smallest integer m with m * w[i] >= x[i + 1]: magnitudes below it lie inside layer i's
        // rectangle under the curve
        k[i] = (uint32_t)std::ceil(x[i + 1] / (double)w[i]);
        uint32_t wb;
        __builtin_memcpy(&wb, &w[i], 4);
        wk[i] = (uint64_t)k[i] << 32 | wb;
    }
}

const Ziggurat ZIG;

// the value of a draw accepted in layer idx with magnitude mag (float32 product, widened)
static inline double zig_x(unsigned idx, uint32_t mag) { return (double)((float)(int32_t)mag * ZIG.w[idx]); }

// the tail beyond R (layer 0), continuing gauss_slow's counter j
static double gauss_tail(uint64_t kx, uint64_t base, uint64_t &j, bool neg) {
    for (;;) {
        const double xx = -std::log1p(-u53(wy_at(kx, base + j++))) / ZIG.r;
        const double yy = -std::log1p(-u53(wy_at(kx, base + j++)));
        if (yy + yy > xx * xx) return neg ? -(ZIG.r + xx) : ZIG.r + xx;
    }
}

// wedge test y < exp(-x^2/2) with y uniform in layer idx's strip [f[idx], f[idx+1]), on failure a new
// 32-bit draw (the low half of the next extra word)
double gauss_slow(uint64_t kx, uint64_t id, uint32_t u) {
    const uint64_t base = id * 64;
    uint64_t j = 0;
    for (;;) {
        const unsigned idx = u & (ZIG_LAYERS - 1);
        const bool neg = (u & ZIG_SIGN) != 0;
        const uint32_t mag = u >> ZIG_SHIFT;
        const double x = zig_x(idx, mag);
        if (mag < ZIG.k[idx]) return neg ? -x : x;
        if (idx == 0) return gauss_tail(kx, base, j, neg);
        const double y = ZIG.f[idx] + u53(wy_at(kx, base + j++)) * (ZIG.f[idx + 1] - ZIG.f[idx]);
        if (y < zf(x)) return neg ? -x : x;
        u = (uint32_t)wy_at(kx, base + j++);
    }
}

static inline uint64_t row_words(int64_t n) { return (uint64_t)((n + 1) / 2); }

// the 32-bit draw i of the row whose words start at wb: a half of word wb + i / 2
static inline uint32_t draw_u32(uint64_t kn, uint64_t wb, int64_t i) {
    const uint64_t w = wy_at(kn, wb + (uint64_t)(i / 2));
    return (i & 1) ? (uint32_t)(w >> 32) : (uint32_t)w;
}

// the draws of row `row` in scalar code, one word per pair of draws
static void gauss_row_scalar(uint64_t kn, uint64_t kx, uint64_t row, int64_t n, double sigma, double *out) {
    const uint64_t wb = row * row_words(n), ib = row * (uint64_t)n;
    for (int64_t i = 0; i < n; i += 2) {
        const uint64_t r = wy_at(kn, wb + (uint64_t)(i / 2));
        out[i] = sigma * gauss_u32(kx, ib + (uint64_t)i, (uint32_t)r);
        if (i + 1 < n) out[i + 1] = sigma * gauss_u32(kx, ib + (uint64_t)i + 1, (uint32_t)(r >> 32));
    }
}

#define LSM_AVX512_NOISE __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,bmi2")))

// wyrand's 64 x 64 -> 128 product folded (hi ^ lo), 8 lanes, from four 32 x 32 -> 64 products
LSM_AVX512_NOISE static inline __m512i mum8(__m512i s, __m512i t) {
    const __m512i M32 = _mm512_set1_epi64(0xffffffffLL);
    const __m512i sh = _mm512_srli_epi64(s, 32), th = _mm512_srli_epi64(t, 32);
    const __m512i p00 = _mm512_mul_epu32(s, t), p01 = _mm512_mul_epu32(s, th), p10 = _mm512_mul_epu32(sh, t),
                  p11 = _mm512_mul_epu32(sh, th);
    const __m512i mid = _mm512_add_epi64(_mm512_add_epi64(_mm512_srli_epi64(p00, 32), _mm512_and_si512(p01, M32)),
                                         _mm512_and_si512(p10, M32));
    const __m512i lo = _mm512_or_si512(_mm512_slli_epi64(mid, 32), _mm512_and_si512(p00, M32));
    const __m512i hi = _mm512_add_epi64(_mm512_add_epi64(p11, _mm512_srli_epi64(p01, 32)),
                                        _mm512_add_epi64(_mm512_srli_epi64(p10, 32), _mm512_srli_epi64(mid, 32)));
    return _mm512_xor_si512(hi, lo);
}

// wy_at(key, c) for 8 counters
LSM_AVX512_NOISE static inline __m512i wy8(uint64_t key, __m512i c) {
    const __m512i s = _mm512_add_epi64(
        _mm512_set1_epi64((long long)key),
        _mm512_mullo_epi64(_mm512_add_epi64(c, _mm512_set1_epi64(1)), _mm512_set1_epi64((long long)WY_P0)));
    return mum8(s, _mm512_xor_si512(s, _mm512_set1_epi64((long long)WY_P1)));
}

// exp(t) for t in [-7.5, 0] with relative error below 1e-15 (Cody-Waite reduction by ln 2, Taylor
// polynomial of degree 13 on |r| <= 0.35 (Estrin), exact scaling by 2^k); only used to decide comparisons
// that are far from the boundary (see gauss_slow_list)
LSM_AVX512_NOISE static inline __m512d exp_approx8(__m512d t) {
    const __m512d kf = _mm512_roundscale_pd(_mm512_mul_pd(t, _mm512_set1_pd(1.4426950408889634)),
                                            _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    // ln 2 = LN2_HI + LN2_LO with LN2_HI having 32 significant bits, so k * LN2_HI is exact for |k| < 2^20
    const __m512d r = _mm512_sub_pd(_mm512_sub_pd(t, _mm512_mul_pd(kf, _mm512_set1_pd(0x1.62e42fefp-1))),
                                    _mm512_mul_pd(kf, _mm512_set1_pd(0x1.473de6af278edp-34)));
    // sum_{q <= 13} r^q / q! by Estrin's scheme (a short dependency chain: this sits on the slow
    // path's critical path)
    const __m512d r2 = _mm512_mul_pd(r, r), r4 = _mm512_mul_pd(r2, r2), r8 = _mm512_mul_pd(r4, r4);
#define LSM_LIN(a0, a1) _mm512_add_pd(_mm512_set1_pd(a0), _mm512_mul_pd(_mm512_set1_pd(a1), r))
    const __m512d q01 = LSM_LIN(1.0, 1.0), q23 = LSM_LIN(1.0 / 2, 1.0 / 6), q45 = LSM_LIN(1.0 / 24, 1.0 / 120),
                  q67 = LSM_LIN(1.0 / 720, 1.0 / 5040), q89 = LSM_LIN(1.0 / 40320, 1.0 / 362880),
                  qab = LSM_LIN(1.0 / 3628800, 1.0 / 39916800), qcd = LSM_LIN(1.0 / 479001600, 1.0 / 6227020800.0);
#undef LSM_LIN
    const __m512d q03 = _mm512_add_pd(q01, _mm512_mul_pd(q23, r2)), q47 = _mm512_add_pd(q45, _mm512_mul_pd(q67, r2)),
                  q8b = _mm512_add_pd(q89, _mm512_mul_pd(qab, r2));
    const __m512d q07 = _mm512_add_pd(q03, _mm512_mul_pd(q47, r4)), q8d = _mm512_add_pd(q8b, _mm512_mul_pd(qcd, r4));
    const __m512d p = _mm512_add_pd(q07, _mm512_mul_pd(q8d, r8));
    const __m512i e = _mm512_slli_epi64(_mm512_add_epi64(_mm512_cvtpd_epi64(kf), _mm512_set1_epi64(1023)), 52);
    return _mm512_mul_pd(p, _mm512_castsi512_pd(e));
}

// gauss_slow for a list of draws (32-bit draws uu[q], extra-stream states ss[q] = kx + (id * 64 + 1) P0,
// extra-counter bases bb[q] = id * 64, output positions pp[q]), written as sigma * value to out[pp[q]]: the same algorithm, counters and
// doubles lane by lane, 8 lanes that are refilled from the list as they finish. The wedge test
// y < exp(-0.5 x x) is decided with exp_approx8 when y is more than 1e-13 (relative) away from it --
// std::exp and the approximation are both within 1e-15 -- and otherwise (in practice never) with
// std::exp itself; the rare tail draws (layer 0) finish in scalar code.
LSM_AVX512_NOISE static void gauss_slow_list(uint64_t kx, const uint64_t *uu, const uint64_t *ss, const uint64_t *bb,
                                             const int64_t *pp, int64_t cnt, double sigma, double *out) {
    const __m512i MIDX = _mm512_set1_epi64(ZIG_LAYERS - 1), MSGN = _mm512_set1_epi64(ZIG_SIGN),
                  M32 = _mm512_set1_epi64(0xffffffffLL), ONE = _mm512_set1_epi64(1),
                  P0v = _mm512_set1_epi64((long long)WY_P0), P1v = _mm512_set1_epi64((long long)WY_P1);
    const __m512d SIG = _mm512_set1_pd(sigma);
    __m512i R = _mm512_setzero_si512(), S = R, J = R, P = R, B = R;
    __mmask8 act = 0;
    int64_t next = 0;
    alignas(64) uint64_t tr_[8], tj[8], tb[8];
    alignas(64) int64_t tp[8];
    alignas(64) double tx[8], ty[8];
    for (;;) {
        const __mmask8 fr = (__mmask8)~act;
        if (next < cnt && fr) {  // refill the free lanes, in list order
            __mmask8 k = fr;
            const int64_t avail = cnt - next;
            if (avail < __builtin_popcount((unsigned)fr)) k = (__mmask8)_pdep_u32((1u << avail) - 1, fr);
            R = _mm512_mask_expandloadu_epi64(R, k, uu + next);
            S = _mm512_mask_expandloadu_epi64(S, k, ss + next);
            P = _mm512_mask_expandloadu_epi64(P, k, pp + next);
            B = _mm512_mask_expandloadu_epi64(B, k, bb + next);
            J = _mm512_mask_mov_epi64(J, k, _mm512_setzero_si512());
            next += __builtin_popcount((unsigned)k);
            act |= k;
        }
        if (!act) break;
        const __m512i idx = _mm512_and_si512(R, MIDX);
        const __m512i mag = _mm512_srli_epi64(R, ZIG_SHIFT);
        const __m512i sgn = _mm512_slli_epi64(_mm512_and_si512(R, MSGN), 63 - ZIG_BITS);
        const __m256 xf = _mm256_mul_ps(_mm512_cvtepi64_ps(mag), _mm512_mask_i64gather_ps(_mm256_setzero_ps(), act, idx, ZIG.w, 4));
        const __m512d x = _mm512_cvtps_pd(xf);
        const __m512d sx = _mm512_mul_pd(_mm512_xor_pd(x, _mm512_castsi512_pd(sgn)), SIG);
        const __m512i kk = _mm512_cvtepu32_epi64(
            _mm512_mask_i64gather_epi32(_mm256_setzero_si256(), act, idx, (const int *)ZIG.k, 4));
        const __mmask8 fast = act & _mm512_cmplt_epu64_mask(mag, kk);
        if (fast) _mm512_mask_i64scatter_pd(out, fast, P, sx, 8);
        act &= ~fast;
        const __mmask8 t0 = act & _mm512_cmpeq_epi64_mask(idx, _mm512_setzero_si512());
        if (__builtin_expect(t0 != 0, 0)) {  // the tail beyond R, in scalar code
            _mm512_store_epi64(tr_, R);
            _mm512_store_epi64(tj, J);
            _mm512_store_epi64(tb, B);
            _mm512_store_epi64(tp, P);
            for (int q = 0; q < 8; ++q) {
                if (!(t0 >> q & 1)) continue;
                uint64_t jj = tj[q];
                out[tp[q]] = sigma * gauss_tail(kx, tb[q], jj, (tr_[q] & ZIG_SIGN) != 0);
            }
            act &= ~t0;
        }
        if (!act) continue;
        // wedge: y = f[idx] + U (f[idx + 1] - f[idx]) against exp(-0.5 x x)
        const __m512i u = mum8(S, _mm512_xor_si512(S, P1v));
        S = _mm512_add_epi64(S, P0v);
        J = _mm512_add_epi64(J, ONE);
        const __m512d U = _mm512_mul_pd(_mm512_cvtepi64_pd(_mm512_srli_epi64(u, 11)), _mm512_set1_pd(0x1.0p-53));
        const __m512d f0 = _mm512_mask_i64gather_pd(_mm512_setzero_pd(), act, idx, ZIG.f, 8);
        const __m512d f1 = _mm512_mask_i64gather_pd(_mm512_setzero_pd(), act, _mm512_add_epi64(idx, ONE), ZIG.f, 8);
        const __m512d y = _mm512_add_pd(f0, _mm512_mul_pd(U, _mm512_sub_pd(f1, f0)));
        const __m512d e = exp_approx8(_mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(-0.5), x), x));
        const __mmask8 lt = act & _mm512_cmp_pd_mask(y, _mm512_mul_pd(e, _mm512_set1_pd(1.0 - 1e-13)), _CMP_LT_OQ);
        const __mmask8 ge = act & _mm512_cmp_pd_mask(y, _mm512_mul_pd(e, _mm512_set1_pd(1.0 + 1e-13)), _CMP_GE_OQ);
        __mmask8 acc = lt;
        const __mmask8 amb = act & ~(lt | ge);
        if (__builtin_expect(amb != 0, 0)) {
            _mm512_store_pd(tx, x);
            _mm512_store_pd(ty, y);
            for (int q = 0; q < 8; ++q)
                if (amb >> q & 1 && ty[q] < zf(tx[q])) acc |= (__mmask8)(1u << q);
        }
        if (acc) _mm512_mask_i64scatter_pd(out, acc, P, sx, 8);
        act &= ~acc;
        // rejected: a new 32-bit draw, the low half of the next extra word
        R = _mm512_mask_mov_epi64(R, act, _mm512_and_si512(mum8(S, _mm512_xor_si512(S, P1v)), M32));
        S = _mm512_add_epi64(S, P0v);
        J = _mm512_add_epi64(J, ONE);
    }
}

// 16 draws (8 words of state sv, advanced) from lane i of row o on, r * stride in RB; a row's last
// vector stores only its first `live` lanes (the words past the row are computed and dropped). The
// positions of the lanes that miss the fast test are appended to slow[ns ...].
LSM_AVX512_NOISE static inline __attribute__((always_inline)) void draw16(__m512i &sv, int64_t i, __mmask16 live,
                                                                       __m512i RB, __m512d SIG, double *o,
                                                                       int32_t *slow, int64_t &ns) {
    const __m512i MIDX = _mm512_set1_epi32(ZIG_LAYERS - 1);
    const __m512i EVEN = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
    const __m512i ODD = _mm512_set_epi32(31, 29, 27, 25, 23, 21, 19, 17, 15, 13, 11, 9, 7, 5, 3, 1);
    const __m512i SGN = _mm512_set1_epi32((int)0x80000000u);
    const __m512i LANE = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
    const __m512i P1v = _mm512_set1_epi64((long long)WY_P1), P8 = _mm512_set1_epi64((long long)(8 * WY_P0));
    const __m512i u = mum8(sv, _mm512_xor_si512(sv, P1v));  // 16 draws: dword 2q = low half of word q
    sv = _mm512_add_epi64(sv, P8);
    const __m512i idx = _mm512_and_si512(u, MIDX);
    const __m512i mag = _mm512_srli_epi32(u, ZIG_SHIFT);
    // w and k of 16 layers from two 8-lane gathers of (k, w) pairs, split by two permutes
    const __m512i g0 = _mm512_i32gather_epi64(_mm512_castsi512_si256(idx), (const long long *)ZIG.wk, 8);
    const __m512i g1 = _mm512_i32gather_epi64(_mm512_extracti64x4_epi64(idx, 1), (const long long *)ZIG.wk, 8);
    const __m512 w = _mm512_castsi512_ps(_mm512_permutex2var_epi32(g0, EVEN, g1));
    const __m512i kk = _mm512_permutex2var_epi32(g0, ODD, g1);
    const __m512 x = _mm512_castsi512_ps(_mm512_xor_si512(
        _mm512_castps_si512(_mm512_mul_ps(_mm512_cvtepi32_ps(mag), w)),
        _mm512_and_si512(_mm512_slli_epi32(u, 31 - ZIG_BITS), SGN)));
    const __m512d x0 = _mm512_mul_pd(_mm512_cvtps_pd(_mm512_castps512_ps256(x)), SIG);
    const __m512d x1 = _mm512_mul_pd(_mm512_cvtps_pd(_mm512_extractf32x8_ps(x, 1)), SIG);
    const __mmask8 llo = (__mmask8)live, lhi = (__mmask8)(live >> 8);
    if (live == 0xffff) {
        _mm512_storeu_pd(o + i, x0);
        _mm512_storeu_pd(o + i + 8, x1);
    } else {
        _mm512_mask_storeu_pd(o + i, llo, x0);
        _mm512_mask_storeu_pd(o + i + 8, lhi, x1);
    }
    const __mmask16 bad = _mm512_mask_cmpge_epu32_mask(live, mag, kk);
    // positions r * stride + i + lane (32-bit: the caller keeps R * stride below 2^31), one compress
    _mm512_storeu_si512((void *)(slow + ns),
                        _mm512_maskz_compress_epi32(bad, _mm512_add_epi32(LANE, _mm512_add_epi32(RB, _mm512_set1_epi32((int)i)))));
    ns += __builtin_popcount((unsigned)bad);
}

constexpr int64_t SLOW_CHUNK = 256;

// Rows row0 .. row0 + R - 1 of n draws, row r at out + r * stride. 16 draws (8 words) per iteration:
// the fast path for every lane, written out; the positions of the lanes that missed the fast test
// are appended to a list by a register compress (no branch per vector) and finished by
// gauss_slow_list after the last row (several rows at a time keep its 8 lanes busy).
LSM_AVX512_NOISE static void gauss_rows_avx512(uint64_t kn, uint64_t kx, uint64_t row0, int64_t R, int64_t n,
                                              int64_t stride, double sigma, double *out) {
    if (R > 1 && R * stride > (int64_t)INT32_MAX) {  // the slow list's positions are int32: row by row
        for (int64_t r = 0; r < R; ++r) gauss_rows_avx512(kn, kx, row0 + (uint64_t)r, 1, n, stride, sigma, out + r * stride);
        return;
    }
    const __m512d SIG = _mm512_set1_pd(sigma);
    const uint64_t nw = row_words(n);
    // the slow list holds positions r * stride + i
    int32_t slow_stack[2048 + 16];
    std::vector<int32_t> slow_heap;
    int32_t *slow = slow_stack;
    if (R * n > 2048) {
        slow_heap.resize((size_t)(R * n) + 16);
        slow = slow_heap.data();
    }
    int64_t ns = 0;
    for (int64_t r = 0; r < R; ++r) {
        const uint64_t row = row0 + (uint64_t)r, wb = row * nw;
        double *o = out + r * stride;
        // state of word q = kn + (wb + q + 1) P0 (mod 2^64), advanced by 8 P0 per vector
        const uint64_t s0 = kn + (wb + 1) * WY_P0;
        __m512i sv = _mm512_add_epi64(_mm512_set1_epi64((long long)s0),
                                      _mm512_mullo_epi64(_mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0),
                                                         _mm512_set1_epi64((long long)WY_P0)));
        const __m512i RB = _mm512_set1_epi32((int)(r * stride));
        int64_t i = 0;
        for (; i + 16 <= n; i += 16) draw16(sv, i, (__mmask16)0xffff, RB, SIG, o, slow, ns);
        if (i < n) draw16(sv, i, (__mmask16)((1u << (n - i)) - 1), RB, SIG, o, slow, ns);
    }
    // the slow draws of the vector parts: their 32-bit draws and extra-stream states, then all at once
    for (int64_t q0 = 0; q0 < ns; q0 += SLOW_CHUNK) {
        const int64_t cnt = std::min<int64_t>(SLOW_CHUNK, ns - q0);
        alignas(64) uint64_t uu[SLOW_CHUNK], ss[SLOW_CHUNK], bb[SLOW_CHUNK];
        alignas(64) int64_t pp[SLOW_CHUNK];
        for (int64_t q = 0; q < cnt; ++q) {
            const int64_t p = slow[q0 + q], r = p / stride, i = p - r * stride;
            const uint64_t row = row0 + (uint64_t)r;
            uu[q] = draw_u32(kn, row * nw, i);
            bb[q] = (row * (uint64_t)n + (uint64_t)i) * 64;
            ss[q] = kx + (bb[q] + 1) * WY_P0;
            pp[q] = p;
        }
        gauss_slow_list(kx, uu, ss, bb, pp, cnt, sigma, out);
    }
}

// ---- AVX2: 8 draws (4 wyrand words) per vector, the same bits as the scalar code ----
#define LSM_AVX2_NOISE __attribute__((target("avx2,bmi2")))

// wyrand's 64 x 64 -> 128 product folded (hi ^ lo), 4 lanes, from four 32 x 32 -> 64 products
LSM_AVX2_NOISE static inline __m256i mum4(__m256i s, __m256i t) {
    const __m256i M32 = _mm256_set1_epi64x(0xffffffffLL);
    const __m256i sh = _mm256_srli_epi64(s, 32), th = _mm256_srli_epi64(t, 32);
    const __m256i p00 = _mm256_mul_epu32(s, t), p01 = _mm256_mul_epu32(s, th), p10 = _mm256_mul_epu32(sh, t),
                  p11 = _mm256_mul_epu32(sh, th);
    const __m256i mid = _mm256_add_epi64(_mm256_add_epi64(_mm256_srli_epi64(p00, 32), _mm256_and_si256(p01, M32)),
                                         _mm256_and_si256(p10, M32));
    const __m256i lo = _mm256_or_si256(_mm256_slli_epi64(mid, 32), _mm256_and_si256(p00, M32));
    const __m256i hi = _mm256_add_epi64(_mm256_add_epi64(p11, _mm256_srli_epi64(p01, 32)),
                                        _mm256_add_epi64(_mm256_srli_epi64(p10, 32), _mm256_srli_epi64(mid, 32)));
    return _mm256_xor_si256(hi, lo);
}

Compress8::Compress8() {
    for (int m = 0; m < 256; ++m) {
        int c = 0;
        for (int q = 0; q < 8; ++q)
            if (m >> q & 1) idx[m][c++] = q;
        for (; c < 8; ++c) idx[m][c] = 0;
    }
}
const Compress8 COMPRESS8;

SpikeBytes::SpikeBytes() {
    for (int m = 0; m < 256; ++m) {
        b[m] = 0;
        for (int q = 0; q < 8; ++q) b[m] |= (uint64_t)(m >> q & 1) << (8 * q);
    }
}
const SpikeBytes SPIKE_BYTES;

// 8 draws (4 words of state sv, advanced) from lane i of row o on; the first c lanes are stored (c < 8:
// a row's last vector); the positions i + lane of the live lanes that miss the fast
// test are appended to slow[ns ...]
LSM_AVX2_NOISE static inline __attribute__((always_inline)) void draw8(__m256i &sv, int64_t i, int c, __m256d SIG,
                                                                    double *o, int32_t *slow, int64_t &ns) {
    const __m256i MIDX = _mm256_set1_epi32(ZIG_LAYERS - 1);
    const __m256i SGN = _mm256_set1_epi32((int)0x80000000u);
    const __m256i P1v = _mm256_set1_epi64x((long long)WY_P1), P4 = _mm256_set1_epi64x((long long)(4 * WY_P0));
    const __m256i u = mum4(sv, _mm256_xor_si256(sv, P1v));  // dword 2q = low half of word q: draws i .. i + 7
    sv = _mm256_add_epi64(sv, P4);
    const __m256i idx = _mm256_and_si256(u, MIDX);
    const __m256i mag = _mm256_srli_epi32(u, ZIG_SHIFT);
    // (k, w) pairs of 8 layers from two 4-lane 64-bit gathers, split by two shuffles and a lane permute
    const __m256i g0 = _mm256_i32gather_epi64((const long long *)ZIG.wk, _mm256_castsi256_si128(idx), 8);
    const __m256i g1 = _mm256_i32gather_epi64((const long long *)ZIG.wk, _mm256_extracti128_si256(idx, 1), 8);
    const __m256 w = _mm256_castpd_ps(_mm256_permute4x64_pd(
        _mm256_castps_pd(_mm256_shuffle_ps(_mm256_castsi256_ps(g0), _mm256_castsi256_ps(g1), 0x88)), 0xd8));
    const __m256i kk = _mm256_permute4x64_epi64(
        _mm256_castps_si256(_mm256_shuffle_ps(_mm256_castsi256_ps(g0), _mm256_castsi256_ps(g1), 0xdd)), 0xd8);
    const __m256 x = _mm256_castsi256_ps(_mm256_xor_si256(_mm256_castps_si256(_mm256_mul_ps(_mm256_cvtepi32_ps(mag), w)),
                                                          _mm256_and_si256(_mm256_slli_epi32(u, 31 - ZIG_BITS), SGN)));
    const __m256d x0 = _mm256_mul_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(x)), SIG);
    const __m256d x1 = _mm256_mul_pd(_mm256_cvtps_pd(_mm256_extractf128_ps(x, 1)), SIG);
    if (c == 8) {
        _mm256_storeu_pd(o + i, x0);
        _mm256_storeu_pd(o + i + 4, x1);
    } else {  // the first c lanes
        const __m256i L = _mm256_set_epi64x(3, 2, 1, 0);
        _mm256_maskstore_pd(o + i, _mm256_cmpgt_epi64(_mm256_set1_epi64x(c), L), x0);
        _mm256_maskstore_pd(o + i + 4, _mm256_cmpgt_epi64(_mm256_set1_epi64x(c - 4), L), x1);
    }
    const unsigned live = (1u << c) - 1;
    // magnitudes and k are below 2^23: the signed compare is the unsigned one
    const unsigned bad = live & ~(unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(kk, mag)));
    const __m256i pos = _mm256_add_epi32(_mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0), _mm256_set1_epi32((int)i));
    _mm256_storeu_si256((__m256i *)(slow + ns),
                        _mm256_permutevar8x32_epi32(pos,
                                                    _mm256_load_si256((const __m256i *)COMPRESS8.idx[bad])));
    ns += __builtin_popcount(bad);
}

// Rows row0 .. row0 + R - 1 as gauss_rows_avx512 draws them, 8 draws per vector; the draws that miss
// the fast test are collected per row and finished by gauss_slow (scalar: 1.5 % of the draws)
LSM_AVX2_NOISE static void gauss_rows_avx2(uint64_t kn, uint64_t kx, uint64_t row0, int64_t R, int64_t n,
                                          int64_t stride, double sigma, double *out) {
    const __m256d SIG = _mm256_set1_pd(sigma);
    const uint64_t nw = row_words(n);
    int32_t slow_stack[1024 + 8];
    std::vector<int32_t> slow_heap;
    int32_t *slow = slow_stack;
    if (n > 1024) {
        slow_heap.resize((size_t)n + 8);
        slow = slow_heap.data();
    }
    for (int64_t r = 0; r < R; ++r) {
        const uint64_t row = row0 + (uint64_t)r, wb = row * nw;
        double *o = out + r * stride;
        const uint64_t s0 = kn + (wb + 1) * WY_P0;
        __m256i sv = _mm256_set_epi64x((long long)(s0 + 3 * WY_P0), (long long)(s0 + 2 * WY_P0),
                                       (long long)(s0 + WY_P0), (long long)s0);
        int64_t ns = 0, i = 0;
        for (; i + 8 <= n; i += 8) draw8(sv, i, 8, SIG, o, slow, ns);
        if (i < n) draw8(sv, i, (int)(n - i), SIG, o, slow, ns);
        const uint64_t ib = row * (uint64_t)n;
        for (int64_t q = 0; q < ns; ++q) {
            const int64_t p = slow[q];
            o[p] = sigma * gauss_slow(kx, ib + (uint64_t)p, draw_u32(kn, wb, p));
        }
    }
}

void gauss_rows(uint64_t kn, uint64_t kx, uint64_t row0, int64_t rows, int64_t n, int64_t stride, double sigma,
                double *out) {
    if (isa_level() == 2) {
        gauss_rows_avx512(kn, kx, row0, rows, n, stride, sigma, out);
        return;
    }
    if (isa_level() == 1) {
        gauss_rows_avx2(kn, kx, row0, rows, n, stride, sigma, out);
        return;
    }
    for (int64_t r = 0; r < rows; ++r) gauss_row_scalar(kn, kx, row0 + (uint64_t)r, n, sigma, out + r * stride);
}

void fill_noise(uint64_t seed, int64_t step0, int64_t steps, int64_t n, double sigma, double *out) {
    const uint64_t kn = stream_key(seed, DOMAIN_NOISE), kx = stream_key(seed, DOMAIN_EXTRA);
    for (int64_t k = 0; k < steps; k += NOISE_ROWS)  // in blocks, as a trial draws them (same values)
        gauss_rows(kn, kx, (uint64_t)(step0 + k), std::min<int64_t>(NOISE_ROWS, steps - k), n, n, sigma, out + k * n);
}

void fill_resets(uint64_t seed, int64_t step, int64_t n, double lo, double hi, double *out) {
    const uint64_t kr = stream_key(seed, DOMAIN_RESET);
    const uint64_t base = (uint64_t)step * (uint64_t)n;
    const double span = hi - lo;
    for (int64_t i = 0; i < n; ++i) out[i] = lo + span * u53(wy_at(kr, base + (uint64_t)i));
}

}  // namespace lsm
