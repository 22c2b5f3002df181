// LSM simulator core: the step semantics of lsmarm.params, written once for every entry point
// (per-step, whole trial, closed loop, batches). The readable numpy twins are in
// tests/reference_steppers.py; both must change together.
#include "lsm.hpp"

#include <immintrin.h>

#ifndef _WIN32
#include <pthread.h>
#endif

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <limits>
#include <unordered_map>

namespace lsm {

#define LSM_INLINE inline __attribute__((always_inline))
#define LSM_AVX512_FN __attribute__((target("avx512f,avx512dq,bmi2")))
#define LSM_AVX512_BW __attribute__((target("avx512f,avx512dq,avx512bw,bmi2")))

// ------------------------------------------------------------------------------------------------
// model

void Model::build(const int64_t *pre, const int64_t *post_, const double *w_, const int64_t *dsteps,
                  const double *U_, const double *D_, const double *F_, int64_t S) {
    inh_bits.assign((size_t)(padded(n) / 8 + 8), 0);
    tref_typed = true;
    bool seen_e = false, seen_i = false;
    for (int64_t i = 0; i < n; ++i) {
        if (inh[i]) inh_bits[(size_t)(i >> 3)] |= (uint8_t)(1u << (i & 7));
        double &ref = inh[i] ? tref_i : tref_e;
        bool &seen = inh[i] ? seen_i : seen_e;
        if (!seen) {
            ref = tref[i];
            seen = true;
        }
        // bitwise equality (a NaN tref is refused by the bindings)
        tref_typed = tref_typed && tref[i] == ref;
    }
    // the holds (Model::hold_e), counted with the recursion's own double operations
    hold_ok = true;
    const auto hold_of = [&](double t) {
        int64_t h = 0;
        for (; t > 0.0 && h <= 65535; t = t - dt) ++h;
        hold_ok = hold_ok && h <= 65535;
        return (uint16_t)std::min<int64_t>(h, 65535);
    };
    hold_e = hold_of(tref_e);
    hold_i = hold_of(tref_i);
    holdn.assign((size_t)padded(n) + 8, 0);
    for (int64_t i = 0; i < n; ++i) {
        const double ref = inh[i] ? tref_i : tref_e;
        holdn[(size_t)i] = tref[i] == ref ? (inh[i] ? hold_i : hold_e) : hold_of(tref[i]);
    }
    n_syn = S;
    dmax = 0;
    for (int64_t s = 0; s < S; ++s) dmax = std::max<int64_t>(dmax, dsteps[s]);
    d1 = dmax + 1;
    const int64_t nb = n * d1;
    start.assign(nb + 1, 0);
    for (int64_t s = 0; s < S; ++s) start[pre[s] * d1 + dsteps[s] + 1]++;
    for (int64_t b = 0; b < nb; ++b) start[b + 1] += start[b];
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    post.resize(S);
    w.resize(S);
    U.resize(S);
    D.resize(S);
    F.resize(S);
    orig.resize(S);
    for (int64_t s = 0; s < S; ++s) {  // stable: original order within a (pre, delay) bucket
        const int64_t pos = fill[pre[s] * d1 + dsteps[s]]++;
        post[pos] = (int32_t)post_[s];
        w[pos] = w_[s];
        U[pos] = U_[s];
        D[pos] = D_[s];
        F[pos] = F_[s];
        orig[pos] = s;
    }
    // delivery records, with DCHUNK readable slots past the end (deliver_list copies whole chunks)
    w32 = true;
    for (int64_t q = 0; q < S; ++q) w32 = w32 && (double)(float)w[q] == w[q];
    rec32.clear();
    rec64.clear();
    if (w32)
        rec32.assign(S + DCHUNK, SynRec32{0, 0.0f});
    else
        rec64.assign(S + DCHUNK, SynRec64{0, 0, 0.0});
    for (int64_t p = 0; p < n; ++p)
        for (int64_t b = p * d1; b < (p + 1) * d1; ++b)
            for (int64_t q = start[b]; q < start[b + 1]; ++q) {
                const uint32_t code = (uint32_t)(post[q] + (inh[p] ? padded(n) : 0));
                if (w32)
                    rec32[q] = SynRec32{code, (float)w[q]};
                else
                    rec64[q] = SynRec64{code, 0, w[q]};
            }
    w.resize(S + DCHUNK, 0.0);
}

void Model::index_inputs() {
    in_base.assign(n_inputs, -1);
    for (int64_t u = 0; u < n_inputs; ++u) {
        const int64_t s0 = in_start[u], e = in_start[u + 1];
        if (e == s0) continue;
        bool contiguous = true;
        for (int64_t s = s0 + 1; s < e; ++s)
            if (in_post[s] != in_post[s0] + (s - s0)) contiguous = false;
        if (contiguous) in_base[u] = in_post[s0];
    }
    // the pool: inputs in reverse order (a code's tuning curves shift by one target per input, so
    // each new row then either lies inside the pool or overlaps its tail); rows compared bit for bit
    in_pool.clear();
    in_off.assign(n_inputs, -1);
    std::unordered_map<uint64_t, std::vector<int64_t>> where;  // bits of a pool value -> its positions
    auto bits = [](double x) {
        uint64_t b;
        __builtin_memcpy(&b, &x, 8);
        return b;
    };
    for (int64_t u = n_inputs - 1; u >= 0; --u) {
        if (in_base[u] < 0) continue;
        const double *row = in_w.data() + in_start[u];
        const int64_t len = in_start[u + 1] - in_start[u], P = (int64_t)in_pool.size();
        int64_t at = P;  // default: append the whole row
        auto it = where.find(bits(row[0]));
        if (it != where.end()) {
            int tried = 0;
            for (int64_t c : it->second) {  // ascending positions: the first fit is inside or the longest overlap
                if (++tried > 64) break;
                const int64_t m = std::min(len, P - c);
                if (std::memcmp(in_pool.data() + c, row, (size_t)m * sizeof(double)) == 0) {
                    at = c;
                    break;
                }
            }
        }
        in_off[u] = at;
        for (int64_t j = P - at; j < len; ++j) {
            where[bits(row[j])].push_back((int64_t)in_pool.size());
            in_pool.push_back(row[j]);
        }
    }
}

// ------------------------------------------------------------------------------------------------
// trial

int64_t checked_mul(int64_t a, int64_t b, int64_t limit, const char *what) {
    if (a < 0 || b < 0) throw std::length_error(std::string(what) + " must be >= 0");
    if (a != 0 && b > limit / a)
        throw std::length_error(std::string(what) + " = " + std::to_string(a) + " x " + std::to_string(b) +
                                " is out of range; allowed at most " + std::to_string(limit));
    return a * b;
}

static std::string fmt_double(double x) {
    if (std::isnan(x)) return "nan";
    if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", x);
    return buf;
}

std::string NonFinite::message() const {
    static const std::unordered_map<std::string, std::string> what = {
        {"v", "the membrane voltage"}, {"ie", "the excitatory synaptic current"},
        {"ii", "the inhibitory synaptic current"}, {"command", "the command"}, {"output", "the readout output"}};
    std::string s;
    if (trial >= 0) s += "trial " + std::to_string(trial);
    if (liquid >= 0) s += std::string(s.empty() ? "" : ", ") + "liquid " + std::to_string(liquid);
    if (!s.empty()) s += ": ";
    auto it = what.find(quantity);
    s += (it == what.end() ? quantity : it->second) + " " + quantity + "[" + std::to_string(index) + "] became " +
         fmt_double(value) + " at step " + std::to_string(step) + " (the first non-finite value of the trial)";
    return s;
}

// every one of p[0 .. n) finite: (bits & EXP) + 2^52 carries into bit 63 exactly when the exponent is all
// ones (NaN, infinity); the ORs of those sums vectorise on every ISA (SSE2: pand, paddq, por; measured
// 1824 doubles, a 600-neuron trial's v, ie and ii, in about a third of the time of a compare per value)
static bool all_finite(const double *p, int64_t n) {
    constexpr uint64_t EXP = 0x7ff0000000000000ULL, CARRY = 0x0010000000000000ULL;
    uint64_t acc = 0;
    for (int64_t i = 0; i < n; ++i) {
        uint64_t b;
        __builtin_memcpy(&b, p + i, 8);
        acc |= (b & EXP) + CARRY;
    }
    return (acc >> 63) == 0;
}

// every liquid's state (Trial::check_state), NonFinite naming the liquid
__attribute__((noinline)) static void check_liquids(const std::vector<Trial> &trials) {
    for (size_t l = 0; l < trials.size(); ++l) {
        try {
            trials[l].check_state();
        } catch (NonFinite &e) {
            e.liquid = (int)l;
            throw;
        }
    }
}

// the first non-finite of this step's outputs (n_out x J) and command (J): NonFinite (out of line: the
// closed loop's step only tests the values)
[[gnu::cold, gnu::noinline]] static void throw_nonfinite_output(int64_t k, const double *out, int n_out, int J,
                                                                  bool mono, const double *cmd) {
    for (int l = 0; l < n_out; ++l)
        for (int j = 0; j < J; ++j)
            if (!std::isfinite(out[(size_t)l * J + j])) {
                NonFinite e(k, "output", j, out[(size_t)l * J + j]);
                e.liquid = mono ? -1 : l;
                throw e;
            }
    for (int j = 0; j < J; ++j)
        if (!std::isfinite(cmd[j])) throw NonFinite(k, "command", j, cmd[j]);
}

__attribute__((noinline)) void Trial::check_state() const {
    const int64_t n = M->n, np_ = padded(n);
    if (all_finite(v.data(), np_) && all_finite(syn.data(), 2 * np_)) return;
    const double *arr[3] = {v.data(), pie(), pii()};
    const char *name[3] = {"v", "ie", "ii"};
    for (int64_t i = 0; i < np_; ++i)  // the first neuron, then the first quantity of it
        for (int q = 0; q < 3; ++q)
            if (!std::isfinite(arr[q][i])) throw NonFinite(k - 1, name[q], i, arr[q][i]);
}

Trial Trial::snapshot() const {
    Trial c = *this;
    if (!w_eff.empty()) {  // damaged records live in the trial itself
        c.w = c.w_eff.data();
        c.rec32 = c.rec32_eff.data();
        c.rec64 = c.rec64_eff.data();
    }
    return c;
}

void Trial::replay_checked(const int64_t *active, int64_t T) {
    const int64_t G = M->G;
    for (int64_t t = 0; t < T; ++t) {
        advance(active + t * G);
        check_state();
    }
    store_fence();
}

void check_config(const Model &model, const TrialConfig &cfg) {
    const int64_t n = model.n;
    const auto need = [&](bool ok, const std::string &what) {
        if (!ok)
            throw std::invalid_argument("the trial config does not fit this model (" + std::to_string(n) + " neurons, " +
                                        std::to_string(model.n_syn) + " synapses): " + what);
    };
    need((int64_t)cfg.v_init.size() == n && (int64_t)cfg.i_offset.size() == n && (int64_t)cfg.v_reset.size() == n,
         "v_init, i_offset and v_reset have " + std::to_string(cfg.v_init.size()) + ", " +
             std::to_string(cfg.i_offset.size()) + " and " + std::to_string(cfg.v_reset.size()) + " values");
    need(cfg.synapse_alive.empty() || (int64_t)cfg.synapse_alive.size() == model.n_syn,
         "synapse_alive has " + std::to_string(cfg.synapse_alive.size()) + " entries");
    need(cfg.neuron_alive.empty() || (int64_t)cfg.neuron_alive.size() == n,
         "neuron_alive has " + std::to_string(cfg.neuron_alive.size()) + " entries");
    need(!cfg.noise || (cfg.noise_cols == n && cfg.noise_rows >= 1),
         "noise is shaped (" + std::to_string(cfg.noise_rows) + ", " + std::to_string(cfg.noise_cols) + ")");
    need(!cfg.resets || (cfg.reset_cols == n && cfg.reset_rows >= 1),
         "reset_values are shaped (" + std::to_string(cfg.reset_rows) + ", " + std::to_string(cfg.reset_cols) + ")");
}

void Trial::reset(const Model &model, const TrialConfig &cfg) {
    check_config(model, cfg);
    const int64_t n = model.n, np_ = padded(n);
    M = &model;
    k = 0;
    auto padcopy = [&](avec<double> &dst, const std::vector<double> &src) {
        dst.assign(np_, 0.0);
        std::copy(src.begin(), src.end(), dst.begin());
    };
    padcopy(v, cfg.v_init);
    padcopy(ioff, cfg.i_offset);
    padcopy(vr, cfg.v_reset);
    syn.assign(2 * np_, 0.0);
    timer.assign(np_, model.b14 ? -1.0 : 0.0);  // b14: next allowed spike time (s), Brian 1.4's -1
    hold.assign((size_t)np_ + 8, 0);
    amask.assign(np_, 0);
    all_alive = true;
    for (int64_t i = 0; i < n; ++i) {
        amask[i] = (cfg.neuron_alive.empty() || cfg.neuron_alive[i]) ? -1 : 0;
        all_alive = all_alive && amask[i] != 0;
    }
    all_alive = all_alive && n == np_;  // padding lanes are dead lanes
    sflag.assign(np_, 0);
    rec32 = model.rec32.data();
    rec64 = model.rec64.data();
    if (cfg.synapse_alive.empty()) {
        w_eff.clear();
        w = model.w.data();
    } else {  // a cut synapse delivers weight 0
        w_eff.assign(model.n_syn + DCHUNK, 0.0);
        rec32_eff = model.rec32;
        rec64_eff = model.rec64;
        for (int64_t p = 0; p < model.n_syn; ++p) {
            if (cfg.synapse_alive[model.orig[p]]) {
                w_eff[p] = model.w[p];
                continue;
            }
            if (model.w32) rec32_eff[p].w = 0.0f;
            else rec64_eff[p].w = 0.0;
        }
        w = w_eff.data();
        rec32 = rec32_eff.data();
        rec64 = rec64_eff.data();
    }
    if (model.stp) {
        stp.resize(model.n_syn);
        for (int64_t q = 0; q < model.n_syn; ++q) stp[q] = StpState{model.U[q], 1.0, STP_NEVER, model.U[q]};
        sidx.assign(model.n_syn + DCHUNK, 0);
    }
    spikes.buf.assign(np_ + VW, 0);
    drec32.resize(model.w32 ? model.n_syn + DCHUNK : 0);
    drec64.resize(model.w32 ? 0 : model.n_syn + DCHUNK);
    spikes.cnt = 0;
    if (model.sem == EXACT) hist.assign(model.d1, {});
    if (model.sem == SPINNAKER) {
        R = std::max(model.dmax, 1) + 1;
        rbe.assign((size_t)R * np_, 0.0);
        rbi.assign((size_t)R * np_, 0.0);
    }
    noise = cfg.noise;
    noise_rows = cfg.noise_rows;
    sigma = cfg.sigma;
    kn = stream_key(cfg.seed, DOMAIN_NOISE);
    kx = stream_key(cfg.seed, DOMAIN_EXTRA);
    kr = stream_key(cfg.seed, DOMAIN_RESET);
    nbuf.assign((size_t)NOISE_ROWS * np_, 0.0);
    nrow0 = -1;
    noise_block = NOISE_ROWS;
    resets = cfg.resets;
    reset_rows = cfg.reset_rows;
    fx.assign(np_, 0.0);
    smask.assign(np_ / 8 + 8, 0);
    bits_ok = false;
}

void Trial::noise_row(const double *&nz) {
    const int64_t n = M->n;
    if (noise) {
        nz = noise + std::min(k, noise_rows - 1) * n;
        if (n % VW) {  // the vector loops read whole lanes: copy the row into the padded buffer
            std::copy(nz, nz + n, nbuf.begin());
            nz = nbuf.data();
        }
        return;
    }
    // rows are pure functions of (seed, step): drawing a few steps ahead changes no value
    const int64_t np_ = padded(n);
    if (nrow0 < 0 || k < nrow0 || k >= nrow0 + noise_block) {
        nrow0 = k;
        gauss_rows(kn, kx, (uint64_t)k, noise_block, n, np_, sigma, nbuf.data());
    }
    nz = nbuf.data() + (k - nrow0) * np_;
}

// t[j] += w[j], j < len (elementwise: the same sums on any ISA)
__attribute__((target("avx2"))) static void add_dense_avx2(double *__restrict t, const double *__restrict w, int64_t len) {
    int64_t j = 0;
    for (; j + 8 <= len; j += 8) {
        _mm256_storeu_pd(t + j, _mm256_add_pd(_mm256_loadu_pd(t + j), _mm256_loadu_pd(w + j)));
        _mm256_storeu_pd(t + j + 4, _mm256_add_pd(_mm256_loadu_pd(t + j + 4), _mm256_loadu_pd(w + j + 4)));
    }
    for (; j < len; ++j) t[j] += w[j];
}
LSM_AVX512_FN static void add_dense_avx512(double *__restrict t, const double *__restrict w, int64_t len) {
    int64_t j = 0;
    for (; j + 8 <= len; j += 8) _mm512_storeu_pd(t + j, _mm512_add_pd(_mm512_loadu_pd(t + j), _mm512_loadu_pd(w + j)));
    const __mmask8 mk = (__mmask8)((1u << (len - j)) - 1);
    _mm512_mask_storeu_pd(t + j, mk, _mm512_add_pd(_mm512_maskz_loadu_pd(mk, t + j), _mm512_maskz_loadu_pd(mk, w + j)));
}

void Trial::add_input(const int64_t *active, double *target) {
    const Model &m = *M;
    const int isa = isa_level();
    const bool wide = isa == 2, avx2 = isa == 1;
    for (int g = 0; g < m.G; ++g) {
        const int64_t a = active[g];
        if (a < 0) continue;
        const int64_t s0 = m.in_start[a], e = m.in_start[a + 1];
        const int64_t base = m.in_base[a];
        if (base >= 0 && wide) {
            add_dense_avx512(target + base, m.in_pool.data() + m.in_off[a], e - s0);
        } else if (base >= 0 && avx2) {
            add_dense_avx2(target + base, m.in_pool.data() + m.in_off[a], e - s0);
        } else if (base >= 0) {  // targets base, base + 1, ...: a dense, vectorisable add (same sums)
            double *__restrict t = target + base;
            const double *__restrict w = m.in_pool.data() + m.in_off[a];
            const int64_t len = e - s0;
            for (int64_t j = 0; j < len; ++j) t[j] += w[j];
        } else {
            for (int64_t s = s0; s < e; ++s) target[m.in_post[s]] += m.in_w[s];
        }
    }
}

// The static synapses of every spike in `list` with delay d: the same additions in the same order as a
// per-spike loop (pre by pre, each pre's synapses in CSR order), in two passes without unpredictable
// branches (out-degrees vary around 2, the target array with the pre's type): copy each pre's synapse
// records as a fixed chunk into one list, then add them in list order. R: SynRec32 or SynRec64 (the
// model's record type).
template <int D1, class R>  // D1 = 1: no delays (bee), 0: any d1
static inline __attribute__((always_inline)) void deliver_body(const int32_t *list, int64_t cnt, int d, int d1,
                                                               const int64_t *st, const R *rc, R *__restrict out,
                                                               double *__restrict sy) {
    int64_t c = 0;
    for (int64_t q = 0; q < cnt; ++q) {
        const int64_t b = D1 == 1 ? (int64_t)list[q] : (int64_t)list[q] * d1 + d;
        const int64_t s0 = st[b], len = st[b + 1] - s0;
        __builtin_memcpy(out + c, rc + s0, DCHUNK * sizeof(R));
        if (__builtin_expect(len > DCHUNK, 0)) std::copy(rc + s0 + DCHUNK, rc + s0 + len, out + c + DCHUNK);
        c += len;
    }
    for (int64_t q = 0; q < c; ++q) sy[out[q].code] += out[q].weight();
}

// the same copies and additions; the wider targets copy a chunk in fewer vector moves
template <int D1, class R>
__attribute__((target("avx512f,avx512dq,avx512vl,avx2"))) static void deliver_avx512(const int32_t *list, int64_t cnt,
                                                                                    int d, int d1, const int64_t *st,
                                                                                    const R *rc, R *out, double *sy) {
    deliver_body<D1>(list, cnt, d, d1, st, rc, out, sy);
}
template <int D1, class R>
__attribute__((target("avx2"))) static void deliver_avx2(const int32_t *list, int64_t cnt, int d, int d1,
                                                         const int64_t *st, const R *rc, R *out, double *sy) {
    deliver_body<D1>(list, cnt, d, d1, st, rc, out, sy);
}
template <int D1, class R>
static void deliver_sse2(const int32_t *list, int64_t cnt, int d, int d1, const int64_t *st, const R *rc, R *out,
                         double *sy) {
    deliver_body<D1>(list, cnt, d, d1, st, rc, out, sy);
}

template <class R>
static void deliver_records(const Model &m, const int32_t *list, int64_t cnt, int d, const R *rc, R *out, double *sy) {
    typedef void (*Fn)(const int32_t *, int64_t, int, int, const int64_t *, const R *, R *, double *);
    const int isa = isa_level();
    const bool one = m.d1 == 1;
    const Fn f = isa == 2 ? (one ? deliver_avx512<1, R> : deliver_avx512<0, R>)
                 : isa == 1 ? (one ? deliver_avx2<1, R> : deliver_avx2<0, R>)
                            : (one ? deliver_sse2<1, R> : deliver_sse2<0, R>);
    f(list, cnt, d, m.d1, m.start.data(), rc, out, sy);
}

void Trial::deliver_list(const int32_t *list, int64_t cnt, int d) {
    // ie and ii in one array (syn): the target code is the offset
    if (M->w32)
        deliver_records(*M, list, cnt, d, rec32, drec32.data(), syn.data());
    else
        deliver_records(*M, list, cnt, d, rec64, drec64.data(), syn.data());
}

void Model::build_stp_table() {
    const int T = STP_TABLE;
    const int64_t S = (int64_t)F.size();
    stp_exp.assign((size_t)S * 2 * T, 0.0);
    for (int64_t s = 0; s < S; ++s)
        for (int j = 1; j <= T; ++j) {
            const double dtl = (double)j * dt;
            stp_exp[(size_t)s * 2 * T + (j - 1)] = std::exp(-dtl / F[s]);
            stp_exp[(size_t)s * 2 * T + T + (j - 1)] = std::exp(-dtl / D[s]);
        }
}

// deliver_stp's updates of the synapses idx[0 .. c) (distinct), in list order: the exps from the table
// where `exact` says, else std::exp; each synapse's target code and weight from its delivery record (the
// model's or the damaged ones; R: SynRec32 or SynRec64)
template <class R>
static void stp_updates(const Model &m, const int32_t *__restrict idx, int64_t c, int64_t k, unsigned exact,
                        const R *__restrict rc, StpState *__restrict st, double *__restrict sy) {
    constexpr int T = Model::STP_TABLE;
    const double *__restrict tab = m.stp_exp.data();
    const double dt = m.dt, tnow = (double)k * dt;
    for (int64_t q = 0; q < c; ++q) {
        const int32_t s = idx[q];
        StpState &z = st[s];
        const int64_t j = k - z.kl;
        double eF, eD;
        if ((uint64_t)(j - 1) < (uint64_t)T && (exact >> j & 1)) {
            eF = tab[(size_t)s * 2 * T + (j - 1)];
            eD = tab[(size_t)s * 2 * T + T + (j - 1)];
        } else {
            // never delivered: dtl = inf (the exps are 0)
            const double dtl = z.kl == STP_NEVER ? std::numeric_limits<double>::infinity() : tnow - (double)z.kl * dt;
            eF = std::exp(-dtl / m.F[s]);
            eD = std::exp(-dtl / m.D[s]);
        }
        const double Uu = z.U;
        double u = Uu + (z.u - Uu) * eF;
        double x = 1.0 + (z.x - 1.0) * eD;
        sy[rc[s].code] += rc[s].weight() * u * x;
        x = x * (1.0 - u);
        u = u + Uu * (1.0 - u);
        z.u = u;
        z.x = x;
        z.kl = k;
    }
}

// The STP synapses of every spike in `list` with delay d at step k, spike by spike in list order and
// each pre's synapses in CSR order (the additions into ie / ii in the order of a per-spike loop).
// Tsodyks-Markram, evaluated at delivery (thesis section 2.3.7, Table 2.2; Brian Synapses semantics), at
// tnow = k dt; the time since a synapse's last delivery is dtl = k dt - kl dt (doubles, as the times were).
// Two passes, as deliver_list: the synapse indices of every spike as one list (a fixed chunk of DCHUNK
// per spike, so no loop exit per spike to mispredict; out-degrees vary around 2), then the updates in
// list order.
void Trial::deliver_stp(const int32_t *list, int64_t cnt, int d) {
    const Model &m = *M;
    constexpr int T = Model::STP_TABLE;
    const int64_t *__restrict start = m.start.data();
    int32_t *__restrict idx = sidx.data();
    const int d1 = m.d1;
    int64_t c = 0;
    static_assert(DCHUNK == 8, "two 4-lane stores per chunk");
    const __m128i I03 = _mm_set_epi32(3, 2, 1, 0), I47 = _mm_set_epi32(7, 6, 5, 4);
    for (int64_t q = 0; q < cnt; ++q) {
        const int64_t b = (int64_t)list[q] * d1 + d;
        const int32_t s0 = (int32_t)start[b];
        const int64_t len = start[b + 1] - s0;
        const __m128i S0 = _mm_set1_epi32(s0);
        _mm_storeu_si128((__m128i *)(idx + c), _mm_add_epi32(S0, I03));
        _mm_storeu_si128((__m128i *)(idx + c + 4), _mm_add_epi32(S0, I47));
        if (__builtin_expect(len > DCHUNK, 0))
            for (int64_t j = DCHUNK; j < len; ++j) idx[c + j] = s0 + (int32_t)j;
        c += len;
    }
    const double dt = m.dt, tnow = (double)k * dt;
    // exact >> j & 1: the table holds this step's exps for a synapse last delivered j steps ago, i.e.
    // dtl = k dt - (k - j) dt is exactly j dt (the table's argument, so the same bits as std::exp)
    unsigned exact = 0;
    if (!m.stp_exp.empty())
        for (int j = 1; j <= T; ++j)
            if (k >= j && tnow - (double)(k - j) * dt == (double)j * dt) exact |= 1u << j;
    // (4 synapses per AVX2 vector, their records transposed in and out, was slower: 1.60-1.81 against
    // 1.50-1.54 ms per chapter-3 bench trial)
    if (m.w32)
        stp_updates(m, idx, c, k, exact, rec32, stp.data(), syn.data());
    else
        stp_updates(m, idx, c, k, exact, rec64, stp.data(), syn.data());
}

// the filter feed of the loops that do not feed it themselves: x = x * fdecay, then + 1 for this
// step's spikes (the values of the AVX-512 bee loop's x * fdecay, + 1 where it spiked)
void Trial::feed_pass() {
    const int64_t np_ = padded(M->n);
    const double e = M->fdecay;
    double *__restrict x = fx.data();
    for (int64_t i = 0; i < np_; ++i) x[i] = x[i] * e;
    for (int32_t i : spikes) x[i] = x[i] + 1.0;
}

void Trial::read_all(double *out) const { std::copy(fx.begin(), fx.begin() + M->n, out); }

// AVX-512: the spike bits widened to bytes, 64 at a time
LSM_AVX512_BW static void spike_row_avx512(const uint8_t *bits, int64_t n, bool *row) {
    const __m512i ONE = _mm512_set1_epi8(1);
    int64_t i = 0;
    for (; i + 64 <= n; i += 64) {
        uint64_t b;
        __builtin_memcpy(&b, bits + (i >> 3), 8);
        _mm512_storeu_si512((void *)(row + i), _mm512_maskz_mov_epi8(_cvtu64_mask64(b), ONE));
    }
    for (; i < n; ++i) row[i] = bits[i >> 3] >> (i & 7) & 1;
}

void Trial::spike_row(bool *row) const {
    if (bits_ok) {
        if (isa_level() == 2)
            spike_row_avx512(smask.data(), M->n, row);
        else
            for (int64_t i = 0; i < M->n; ++i) row[i] = smask[i >> 3] >> (i & 7) & 1;
        return;
    }
    std::fill(row, row + M->n, false);
    for (int32_t i : spikes) row[i] = true;
}

void Trial::advance(const int64_t *active, double *frow, bool *srow) {
    const double *nz = nullptr;
    // noise is drawn for every neuron each step; drawing it first changes no value
    noise_row(nz);
    bool fed = false;   // the loop fed the filter
    bool rows = false;  // and wrote frow and srow
    switch (M->sem) {
        case BEE:
            fed = rows = step_bee(active, nz, frow, srow);
            break;
        case EXACT:
            step_exact(active, nz);  // its loops feed the filter
            fed = true;
            break;
        default:
            step_spinnaker(active, nz);
            break;
    }
    if (!fed) feed_pass();
    if (!rows) {
        if (frow) std::copy(fx.data(), fx.data() + M->n, frow);
        if (srow) spike_row(srow);
    }
    ++k;
}

// The per-neuron loops run on whole lanes of W doubles (GCC vector extensions), branch-free: spikes and
// holds are close to coin flips per neuron at these rates. Arrays are padded to a multiple of VW with
// dead lanes. Each loop has an AVX2 instance (W = 4) chosen at run time when the CPU has AVX2 and an
// SSE2 instance (W = 2): the same IEEE operations in the same order, hence the same bits (no FMA:
// -ffp-contract=off, and the avx2 target does not enable FMA instructions).
//
// Measured (round 2, in-process A/B on the benchmark trials): the AVX-512 bee loop is fastest lean.
// Fusing more work into it made whole trials slower (round 2): the external input adds (a range test
// per input group and block, +4-7 %), the filter feed and read while the filter was m E[s - t_last]
// (a gather per 8 neurons, +2-5 %), the noise draw (+15-25 %); so did a pull delivery (incoming
// synapses as 8-lane slots tested against a spike bitset: ~300 slot vectors per step cost more than
// the ~250 scalar adds of the push delivery at these rates, +5-10 %). The recursive filter (two
// operations per 8 neurons) and the raster row are fused (round 4: -12 % and -5 % per open-loop trial).

typedef double vd2 __attribute__((vector_size(16)));
typedef int64_t vm2 __attribute__((vector_size(16)));
typedef double vd4 __attribute__((vector_size(32)));
typedef int64_t vm4 __attribute__((vector_size(32)));
typedef double vd8 __attribute__((vector_size(64)));
typedef int64_t vm8 __attribute__((vector_size(64)));
template <int W>
struct VT;
template <>
struct VT<8> {
    typedef vd8 d;
    typedef vm8 m;
};
template <>
struct VT<2> {
    typedef vd2 d;
    typedef vm2 m;
};
template <>
struct VT<4> {
    typedef vd4 d;
    typedef vm4 m;
};

template <int W>
struct Lane {
    typedef typename VT<W>::d d;
    typedef typename VT<W>::m m;
    static LSM_INLINE d ld(const double *p) {
        d x;
        __builtin_memcpy(&x, p, sizeof x);
        return x;
    }
    static LSM_INLINE m ldm(const int64_t *p) {
        m x;
        __builtin_memcpy(&x, p, sizeof x);
        return x;
    }
    static LSM_INLINE void st(double *p, d x) { __builtin_memcpy(p, &x, sizeof x); }
    static LSM_INLINE void stm(int64_t *p, m x) { __builtin_memcpy(p, &x, sizeof x); }
    static LSM_INLINE m ones() {
        m x = {};
        return ~x;
    }
    static LSM_INLINE d bc(double x) {
        d r;
        for (int j = 0; j < W; ++j) r[j] = x;
        return r;
    }
};

struct LoopArgs {
    int64_t np;
    int64_t nrow;  // neurons (the row length of frow)
    double *v, *t, *ie, *ii;
    const double *io, *nz, *vr, *tr;
    uint16_t *hc;           // bee: the hold counts (Trial::hold)
    const uint16_t *hn;     // and each neuron's hold (Model::holdn)
    const uint8_t *ib;      // the AVX-512 bee loop: inhibitory bits (Model::inh_bits) with he, hi (Model::hold_e/_i)
    uint16_t he, hi;
    const int64_t *am;
    int64_t *sf;
    double *rbe, *rbi;  // spinnaker: this tick's ring slots
    const double *c;
    double vth, vrest, dt;
    double ts, gap;  // exact with Brian 1.4's rule: this step's time (s) and the gap (Model::b14_dt, b14_gap)
    int32_t *spk_out;  // AVX-512 loops: the spike list is written here directly (count returned)
    uint8_t *smask;    // AVX-512 loops: and the spike bits
    double *fx;        // the AVX-512 bee loop: the filter (fed in the loop, x = x * fdecay + spike)
    double *frow;      // and its read after the step (n,), or null
    bool *srow;        // and this step's spikes as bools (n,), or null
    double fdecay;
    bool all_alive;  // no neuron killed (the padding lanes beyond n are then computed like live ones)
};

// where a loop's spike mask goes: the flag array (then collect_spikes), or for the AVX-512 loops
// straight into the spike list (compress the lane indices of the spiking lanes)
struct FlagSink {
    template <class M>
    static LSM_INLINE void put(const LoopArgs &a, int64_t i, M spk, int64_t &) {
        __builtin_memcpy(a.sf + i, &spk, sizeof spk);
    }
};
struct ListSink8 {
    __attribute__((target("avx512f,avx512dq,avx512vl"))) static inline void put(const LoopArgs &a, int64_t i, vm8 spk,
                                                                                   int64_t &cnt) {
        __m512i sv;
        __builtin_memcpy(&sv, &spk, sizeof sv);
        const __mmask8 mk = _mm512_movepi64_mask(sv);
        a.smask[i >> 3] = (uint8_t)mk;
        const __m256i idx = _mm256_add_epi32(_mm256_set1_epi32((int)i), _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0));
        _mm256_storeu_si256((__m256i *)(a.spk_out + cnt), _mm256_maskz_compress_epi32(mk, idx));
        cnt += __builtin_popcount((unsigned)mk);
    }
};

template <int W, class Sink = FlagSink, bool ALL = false>
inline int64_t bee_body(const LoopArgs &a) {
    int64_t cnt = 0;
    // local copies: the lane stores (memcpy) may alias anything, so members of `a` would be reloaded
    double *const __restrict v_ = a.v, *const __restrict ie_ = a.ie, *const __restrict ii_ = a.ii;
    uint16_t *const __restrict hc_ = a.hc;
    const uint16_t *const hn_ = a.hn;
    const double *const io_ = a.io, *const nz_ = a.nz, *const vr_ = a.vr;
    const int64_t *const am_ = a.am;
    const int64_t np = a.np;
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d VTH = L::bc(a.vth), LO = L::bc(-a.vth), VREST = L::bc(a.vrest), KC = L::bc(a.c[2]), KM = L::bc(a.c[3]),
            DE = L::bc(a.c[0]), DI = L::bc(a.c[1]);
    for (int64_t i = 0; i < np; i += W) {
        // ALL: no dead neuron in this trial, the alive mask is all ones (its selects fold away)
        const m al = ALL ? L::ones() : L::ldm(am_ + i);
        const d v0 = L::ld(v_ + i), r = L::ld(vr_ + i);
        const m spk = (v0 >= VTH) & al;
        const d vi = spk ? r : v0;
        // the hold count (Model::hold_e): on a spike the neuron's hold, held while > 0
        m c0, hn;
        for (int j = 0; j < W; ++j) {
            c0[j] = hc_[i + j];
            hn[j] = hn_[i + j];
        }
        const m c = spk ? hn : c0;
        const m held = c > 0;
        const d e = L::ld(ie_ + i), h = L::ld(ii_ + i);
        const d vn = vi + ((e + h + L::ld(io_ + i) + L::ld(nz_ + i)) * KC + (VREST - vi) * KM);
        // the next step's decay (line 1) done here, one pass fewer; same values when they are used
        L::st(ie_ + i, e * DE);
        L::st(ii_ + i, h * DI);
        d vv = held ? r : vn;
        vv = vv < LO ? LO : vv;
        vv = vv > VTH ? VTH : vv;
        L::st(v_ + i, al ? vv : v0);
        const m none = {};
        const m cn = al ? (held ? c - 1 : none) : c0;
        for (int j = 0; j < W; ++j) hc_[i + j] = (uint16_t)cn[j];
        Sink::put(a, i, spk, cnt);
    }
    return cnt;
}

// (exact_body and b14_body also feed the membrane filter: feed_pass's x = x * fdecay, then + 1 where the
// neuron spiked, the same operations on every padded lane, so the same values)
template <int W, class Sink = FlagSink, bool ALL = false>
inline int64_t exact_body(const LoopArgs &a) {
    int64_t cnt = 0;
    // local copies: the lane stores (memcpy) may alias anything, so members of `a` would be reloaded
    // (no v_reset or tref here: exact resets and holds after delivery, in step_exact)
    double *const __restrict v_ = a.v, *const __restrict t_ = a.t, *const __restrict ie_ = a.ie, *const __restrict ii_ = a.ii;
    double *const __restrict fx_ = a.fx;
    const double *const io_ = a.io, *const nz_ = a.nz;
    const int64_t *const am_ = a.am;
    const int64_t np = a.np;
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d PMM = L::bc(a.c[0]), PME = L::bc(a.c[1]), PMI = L::bc(a.c[2]), PMC = L::bc(a.c[3]), PEE = L::bc(a.c[4]),
            PII = L::bc(a.c[5]), VTH = L::bc(a.vth), VREST = L::bc(a.vrest), ZERO = L::bc(0.0),
            FD = L::bc(a.fdecay), ONE = L::bc(1.0);
    for (int64_t i = 0; i < np; i += W) {
        const m al = ALL ? L::ones() : L::ldm(am_ + i);
        const d v0 = L::ld(v_ + i), e = L::ld(ie_ + i), h = L::ld(ii_ + i), t0 = L::ld(t_ + i);
        const d vn = VREST + (v0 - VREST) * PMM + e * PME + h * PMI + (L::ld(io_ + i) + L::ld(nz_ + i)) * PMC;
        const m held = t0 > ZERO;
        const d vi = (held | ~al) ? v0 : vn;
        const m spk = ~held & al & (vi > VTH);
        L::st(v_ + i, vi);
        L::st(t_ + i, al ? ZERO : t0);
        L::st(ie_ + i, al ? e * PEE : e);
        L::st(ii_ + i, al ? h * PII : h);
        const d x = L::ld(fx_ + i) * FD;
        L::st(fx_ + i, spk ? x + ONE : x);
        Sink::put(a, i, spk, cnt);
    }
    return cnt;
}

// "exact" with Brian 1.4's refractoriness as it ran (step_exact): every live neuron integrates, a spike
// needs v > v_thresh and next_allowed (the timer array) <= t; an allowed spike sets next_allowed = t + gap.
template <int W, class Sink = FlagSink, bool ALL = false>
inline int64_t b14_body(const LoopArgs &a) {
    int64_t cnt = 0;
    double *const __restrict v_ = a.v, *const __restrict t_ = a.t, *const __restrict ie_ = a.ie, *const __restrict ii_ = a.ii;
    double *const __restrict fx_ = a.fx;
    const double *const io_ = a.io, *const nz_ = a.nz;
    const int64_t *const am_ = a.am;
    const int64_t np = a.np;
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d PMM = L::bc(a.c[0]), PME = L::bc(a.c[1]), PMI = L::bc(a.c[2]), PMC = L::bc(a.c[3]), PEE = L::bc(a.c[4]),
            PII = L::bc(a.c[5]), VTH = L::bc(a.vth), VREST = L::bc(a.vrest), TS = L::bc(a.ts), NEXT = L::bc(a.ts + a.gap),
            FD = L::bc(a.fdecay), ONE = L::bc(1.0);
    for (int64_t i = 0; i < np; i += W) {
        const m al = ALL ? L::ones() : L::ldm(am_ + i);
        const d v0 = L::ld(v_ + i), e = L::ld(ie_ + i), h = L::ld(ii_ + i), t0 = L::ld(t_ + i);
        const d vn = VREST + (v0 - VREST) * PMM + e * PME + h * PMI + (L::ld(io_ + i) + L::ld(nz_ + i)) * PMC;
        const m spk = al & (vn > VTH) & (t0 <= TS);
        L::st(v_ + i, al ? vn : v0);
        L::st(ie_ + i, al ? e * PEE : e);
        L::st(ii_ + i, al ? h * PII : h);
        L::st(t_ + i, spk ? NEXT : t0);
        const d x = L::ld(fx_ + i) * FD;
        L::st(fx_ + i, spk ? x + ONE : x);
        Sink::put(a, i, spk, cnt);
    }
    return cnt;
}

template <int W, class Sink = FlagSink, bool ALL = false>
inline int64_t spinnaker_body(const LoopArgs &a) {
    int64_t cnt = 0;
    // local copies: the lane stores (memcpy) may alias anything, so members of `a` would be reloaded
    double *const __restrict v_ = a.v, *const __restrict t_ = a.t, *const __restrict ie_ = a.ie, *const __restrict ii_ = a.ii;
    const double *const io_ = a.io, *const nz_ = a.nz, *const vr_ = a.vr, *const tr_ = a.tr;
    const int64_t *const am_ = a.am;
    const int64_t np = a.np;
    double *const __restrict rbe_ = a.rbe, *const __restrict rbi_ = a.rbi;
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d ETC = L::bc(a.c[0]), RM = L::bc(a.c[1]), INITE = L::bc(a.c[2]), INITI = L::bc(a.c[3]),
            DECE = L::bc(a.c[4]), DECI = L::bc(a.c[5]), VTH = L::bc(a.vth), VREST = L::bc(a.vrest), ZERO = L::bc(0.0),
            ONE = L::bc(1.0);
    for (int64_t i = 0; i < np; i += W) {
        const m al = ALL ? L::ones() : L::ldm(am_ + i);
        const d e0 = L::ld(ie_ + i), h0 = L::ld(ii_ + i);
        const d e = e0 + L::ld(rbe_ + i) * INITE, h = h0 + L::ld(rbi_ + i) * INITI;
        L::st(rbe_ + i, ZERO);
        L::st(rbi_ + i, ZERO);
        const d v0 = L::ld(v_ + i), t0 = L::ld(t_ + i);
        const d I = e + h + L::ld(io_ + i) + L::ld(nz_ + i);
        const d alpha = I * RM + VREST;
        const d vn = alpha - ETC * (alpha - v0);
        const m held = t0 > ZERO;
        d vi = held ? v0 : vn;
        d t = held ? t0 - ONE : t0;
        const m spk = (vi >= VTH) & al;
        vi = spk ? L::ld(vr_ + i) : vi;
        t = spk ? L::ld(tr_ + i) : t;
        L::st(v_ + i, al ? vi : v0);
        L::st(t_ + i, al ? t : t0);
        L::st(ie_ + i, al ? e * DECE : e0);
        L::st(ii_ + i, al ? h * DECI : h0);
        Sink::put(a, i, spk, cnt);
    }
    return cnt;
}

// flatten: the loop bodies and the sink are inlined here, where the target allows the intrinsics
#define LSM_AVX512 __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,avx2"), flatten))
// the bee loop written with AVX-512 masks directly (bee_body's operations, in its order, on the same
// values): the generic lane code turns masks into vectors and back, 4-5 more vector operations per 8
// neurons in a loop that the vector ports bound. It also feeds the membrane filter (x = x * fdecay,
// + 1 where the neuron spiked: two operations per 8 neurons where a pass of its own took 15 % of an
// open-loop trial), writes the filter's read to the row `frow` (OUT 0 no row, 1 unaligned stores,
// 2 streaming stores: every row 64-byte aligned; a whole trial's rows do not stay in cache, and
// streaming stores skip the read for ownership; the caller fences once per trial (store_fence): an
// sfence after every row made the next step's stores wait for the row's lines to drain, 4-12 % of an
// open-loop trial) and, RASTER, this step's spikes as bools to `srow`.
// Every array is addressed from its end by one index running from -np to 0, so that the loop keeps
// its pointers in general registers (with a loop bound besides, GCC moved four of them to vector
// registers and back every iteration; -2 % per trial).
template <bool ALL, int OUT, bool RASTER>
LSM_AVX512 static int64_t bee_avx512_body(const LoopArgs &a) {
    const int64_t np = a.np, tail = a.nrow - np;  // tail: -(padding lanes), in (-8, 0]
    double *const __restrict v_ = a.v + np, *const __restrict ie_ = a.ie + np,
                             *const __restrict ii_ = a.ii + np, *const __restrict fx = a.fx + np;
    const double *const io_ = a.io + np, *const nz_ = a.nz + np, *const vr_ = a.vr + np;
    const int64_t *const am_ = a.am + np;
    double *const frow = OUT ? a.frow + np : nullptr;
    bool *const srow = RASTER ? a.srow + np : nullptr;
    int32_t *out = a.spk_out;
    int32_t *const out0 = out;
    uint8_t *bits = a.smask;
    const uint8_t *ibits = a.ib;
    const __m128i HE = _mm_set1_epi16((short)a.he), HI = _mm_set1_epi16((short)a.hi), ONE16 = _mm_set1_epi16(1);
    uint16_t *const hc_ = a.hc + np;
    const __m512d FD = _mm512_set1_pd(a.fdecay), ONE = _mm512_set1_pd(1.0);
    const __m128i ONE8 = _mm_set1_epi8(1);
    const __m512d VTH = _mm512_set1_pd(a.vth), LO = _mm512_set1_pd(-a.vth), VREST = _mm512_set1_pd(a.vrest),
                  KC = _mm512_set1_pd(a.c[2]), KM = _mm512_set1_pd(a.c[3]), DE = _mm512_set1_pd(a.c[0]),
                  DI = _mm512_set1_pd(a.c[1]);
    __m256i lane = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    const __m256i EIGHT = _mm256_set1_epi32(8);
    for (int64_t i = -np; i < 0; i += 8) {
        const __mmask8 al = ALL ? (__mmask8)0xff : _mm512_movepi64_mask(_mm512_loadu_si512((const void *)(am_ + i)));
        const __m512d v0 = _mm512_loadu_pd(v_ + i), r = _mm512_loadu_pd(vr_ + i);
        const __mmask8 spk = _mm512_mask_cmp_pd_mask(al, v0, VTH, _CMP_GE_OQ);
        const __m512d vi = _mm512_mask_mov_pd(v0, spk, r);
        // the hold counts (Model::hold_e), 8 x uint16: on a spike the hold of the neuron's type
        // (Model::tref_typed: the inhibitory bits choose), held while > 0
        const __m128i c0 = _mm_loadu_si128((const __m128i *)(hc_ + i));
        const __m128i c = _mm_mask_mov_epi16(c0, spk, _mm_mask_blend_epi16((__mmask8)*ibits++, HE, HI));
        const __mmask8 held = _mm_test_epi16_mask(c, c);
        const __m512d e = _mm512_loadu_pd(ie_ + i), h = _mm512_loadu_pd(ii_ + i);
        const __m512d sum = _mm512_add_pd(_mm512_add_pd(_mm512_add_pd(e, h), _mm512_loadu_pd(io_ + i)), _mm512_loadu_pd(nz_ + i));
        const __m512d vn =
            _mm512_add_pd(vi, _mm512_add_pd(_mm512_mul_pd(sum, KC), _mm512_mul_pd(_mm512_sub_pd(VREST, vi), KM)));
        _mm512_storeu_pd(ie_ + i, _mm512_mul_pd(e, DE));
        _mm512_storeu_pd(ii_ + i, _mm512_mul_pd(h, DI));
        // clamp [-v_thresh, v_thresh]: vv < LO ? LO : vv, then vv > VTH ? VTH : vv, as max and min (one
        // operation each instead of a compare and a blend; the same values for every finite vv)
        const __m512d vv = _mm512_min_pd(_mm512_max_pd(_mm512_mask_mov_pd(vn, held, r), LO), VTH);
        const __m128i cn = _mm_maskz_sub_epi16(held, c, ONE16);  // held ? c - 1 : 0
        if (ALL) {
            _mm512_storeu_pd(v_ + i, vv);
            _mm_storeu_si128((__m128i *)(hc_ + i), cn);
        } else {
            _mm512_storeu_pd(v_ + i, _mm512_mask_mov_pd(v0, al, vv));
            _mm_storeu_si128((__m128i *)(hc_ + i), _mm_mask_mov_epi16(c0, al, cn));
        }
        *bits++ = (uint8_t)spk;
        _mm256_storeu_si256((__m256i *)out, _mm256_maskz_compress_epi32(spk, lane));
        out += __builtin_popcount((unsigned)spk);
        lane = _mm256_add_epi32(lane, EIGHT);
        // the filter: x * fdecay, + 1 where spiking (dead lanes never spike and stay 0)
        __m512d x = _mm512_mul_pd(_mm512_loadu_pd(fx + i), FD);
        x = _mm512_mask_add_pd(x, spk, x, ONE);
        _mm512_storeu_pd(fx + i, x);
        // the rows hold n lanes: the last vector stores only those (OUT 2: n is a multiple of 8)
        const bool last = i + 8 > tail;
        if (OUT == 2) _mm512_stream_pd(frow + i, x);
        if (OUT == 1) {
            if (last)
                _mm512_mask_storeu_pd(frow + i, (__mmask8)((1u << (tail - i)) - 1), x);
            else
                _mm512_storeu_pd(frow + i, x);
        }
        if (RASTER) {
            const __m128i b8 = _mm_maskz_mov_epi8((__mmask16)spk, ONE8);
            if (last)
                _mm_mask_storeu_epi8(srow + i, (__mmask16)((1u << (tail - i)) - 1), b8);
            else
                _mm_storel_epi64((__m128i *)(srow + i), b8);
        }
    }
    return out - out0;
}
// the fused bee loops' instances by (alive mask, filter row, raster row): B::run<ALL, OUT, RASTER>
template <class B, bool ALL, int OUT>
static int64_t bee_fused_raster(const LoopArgs &a) {
    return a.srow ? B::template run<ALL, OUT, true>(a) : B::template run<ALL, OUT, false>(a);
}
template <class B, bool ALL>
static int64_t bee_fused_out(const LoopArgs &a) {
    if (!a.frow) return bee_fused_raster<B, ALL, 0>(a);
    // streaming stores when every row is 64-byte aligned (rows of a multiple of 8 doubles)
    if (((uintptr_t)a.frow & 63) == 0 && a.nrow % 8 == 0) return bee_fused_raster<B, ALL, 2>(a);
    return bee_fused_raster<B, ALL, 1>(a);
}
template <class B>
static int64_t bee_fused(const LoopArgs &a) {
    return a.all_alive ? bee_fused_out<B, true>(a) : bee_fused_out<B, false>(a);
}
struct BeeAvx512 {
    template <bool ALL, int OUT, bool RASTER>
    static int64_t run(const LoopArgs &a) { return bee_avx512_body<ALL, OUT, RASTER>(a); }
};
static int64_t bee_avx512(const LoopArgs &a) { return bee_fused<BeeAvx512>(a); }
LSM_AVX512 static int64_t exact_avx512(const LoopArgs &a) {
    return a.all_alive ? exact_body<8, ListSink8, true>(a) : exact_body<8, ListSink8, false>(a);
}
LSM_AVX512 static int64_t b14_avx512(const LoopArgs &a) {
    return a.all_alive ? b14_body<8, ListSink8, true>(a) : b14_body<8, ListSink8, false>(a);
}
LSM_AVX512 static int64_t spinnaker_avx512(const LoopArgs &a) {
    return a.all_alive ? spinnaker_body<8, ListSink8, true>(a) : spinnaker_body<8, ListSink8, false>(a);
}
// The bee loop for AVX2 written with intrinsics, 8 neurons (two 4-lane halves) per iteration:
// bee_avx512_body's operations in its order, on the same values, fused the same way (spike list and
// bits, the membrane filter, the filter's row and the raster row). The 8-lane spike and hold masks
// are bytes (movemask), widened to 16-bit lanes for the hold counts by a broadcast and a compare;
// the spike list is a register compress by table (COMPRESS8).
#define LSM_AVX2_BEE __attribute__((target("avx2"), flatten))
static LSM_INLINE __attribute__((target("avx2"))) __m128i bits16(unsigned b) {  // bit q of b -> 16-bit lane q
    const __m128i B = _mm_setr_epi16(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm_cmpeq_epi16(_mm_and_si128(_mm_set1_epi16((short)b), B), B);
}
template <bool ALL, int OUT, bool RASTER>
LSM_AVX2_BEE static int64_t bee_avx2_body(const LoopArgs &a) {
    const int64_t np = a.np, tail = a.nrow - np;  // tail: -(padding lanes), in (-8, 0]
    double *const __restrict v_ = a.v + np, *const __restrict ie_ = a.ie + np,
                             *const __restrict ii_ = a.ii + np, *const __restrict fx = a.fx + np;
    const double *const io_ = a.io + np, *const nz_ = a.nz + np, *const vr_ = a.vr + np;
    const int64_t *const am_ = a.am + np;
    double *const frow = OUT ? a.frow + np : nullptr;
    bool *const srow = RASTER ? a.srow + np : nullptr;
    int32_t *out = a.spk_out;
    int32_t *const out0 = out;
    uint8_t *bits = a.smask;
    const uint8_t *ibits = a.ib;
    const __m128i HE = _mm_set1_epi16((short)a.he), HI = _mm_set1_epi16((short)a.hi), ONE16 = _mm_set1_epi16(1);
    uint16_t *const hc_ = a.hc + np;
    const __m256d FD = _mm256_set1_pd(a.fdecay), ONE = _mm256_set1_pd(1.0);
    const __m256d VTH = _mm256_set1_pd(a.vth), LO = _mm256_set1_pd(-a.vth), VREST = _mm256_set1_pd(a.vrest),
                  KC = _mm256_set1_pd(a.c[2]), KM = _mm256_set1_pd(a.c[3]), DE = _mm256_set1_pd(a.c[0]),
                  DI = _mm256_set1_pd(a.c[1]);
    __m256i lane = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    const __m256i EIGHT = _mm256_set1_epi32(8);
    for (int64_t i = -np; i < 0; i += 8) {
        __m256d al0, al1;
        if (!ALL) {
            al0 = _mm256_castsi256_pd(_mm256_loadu_si256((const __m256i *)(am_ + i)));
            al1 = _mm256_castsi256_pd(_mm256_loadu_si256((const __m256i *)(am_ + i + 4)));
        }
        const __m256d v00 = _mm256_loadu_pd(v_ + i), v01 = _mm256_loadu_pd(v_ + i + 4);
        const __m256d r0 = _mm256_loadu_pd(vr_ + i), r1 = _mm256_loadu_pd(vr_ + i + 4);
        __m256d s0 = _mm256_cmp_pd(v00, VTH, _CMP_GE_OQ), s1 = _mm256_cmp_pd(v01, VTH, _CMP_GE_OQ);
        if (!ALL) {
            s0 = _mm256_and_pd(s0, al0);
            s1 = _mm256_and_pd(s1, al1);
        }
        const unsigned spk = (unsigned)(_mm256_movemask_pd(s0) | _mm256_movemask_pd(s1) << 4);
        const __m256d vi0 = _mm256_blendv_pd(v00, r0, s0), vi1 = _mm256_blendv_pd(v01, r1, s1);
        // the hold counts (Model::hold_e), 8 x uint16: on a spike the hold of the neuron's type, held while > 0
        const __m128i c0 = _mm_loadu_si128((const __m128i *)(hc_ + i));
        const __m128i c = _mm_blendv_epi8(c0, _mm_blendv_epi8(HE, HI, bits16(*ibits++)), bits16(spk));
        const __m128i held = _mm_xor_si128(_mm_cmpeq_epi16(c, _mm_setzero_si128()), _mm_set1_epi16(-1));
        const __m256d h0 = _mm256_castsi256_pd(_mm256_cvtepi16_epi64(held)),
                      h1 = _mm256_castsi256_pd(_mm256_cvtepi16_epi64(_mm_srli_si128(held, 8)));
        const __m256d e0 = _mm256_loadu_pd(ie_ + i), e1 = _mm256_loadu_pd(ie_ + i + 4);
        const __m256d g0 = _mm256_loadu_pd(ii_ + i), g1 = _mm256_loadu_pd(ii_ + i + 4);
        const __m256d sum0 = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(e0, g0), _mm256_loadu_pd(io_ + i)), _mm256_loadu_pd(nz_ + i));
        const __m256d sum1 =
            _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(e1, g1), _mm256_loadu_pd(io_ + i + 4)), _mm256_loadu_pd(nz_ + i + 4));
        const __m256d vn0 = _mm256_add_pd(vi0, _mm256_add_pd(_mm256_mul_pd(sum0, KC), _mm256_mul_pd(_mm256_sub_pd(VREST, vi0), KM)));
        const __m256d vn1 = _mm256_add_pd(vi1, _mm256_add_pd(_mm256_mul_pd(sum1, KC), _mm256_mul_pd(_mm256_sub_pd(VREST, vi1), KM)));
        _mm256_storeu_pd(ie_ + i, _mm256_mul_pd(e0, DE));
        _mm256_storeu_pd(ie_ + i + 4, _mm256_mul_pd(e1, DE));
        _mm256_storeu_pd(ii_ + i, _mm256_mul_pd(g0, DI));
        _mm256_storeu_pd(ii_ + i + 4, _mm256_mul_pd(g1, DI));
        // the clamp as max and min (bee_avx512_body)
        const __m256d vv0 = _mm256_min_pd(_mm256_max_pd(_mm256_blendv_pd(vn0, r0, h0), LO), VTH);
        const __m256d vv1 = _mm256_min_pd(_mm256_max_pd(_mm256_blendv_pd(vn1, r1, h1), LO), VTH);
        const __m128i cn = _mm_and_si128(_mm_sub_epi16(c, ONE16), held);  // held ? c - 1 : 0
        if (ALL) {
            _mm256_storeu_pd(v_ + i, vv0);
            _mm256_storeu_pd(v_ + i + 4, vv1);
            _mm_storeu_si128((__m128i *)(hc_ + i), cn);
        } else {
            _mm256_storeu_pd(v_ + i, _mm256_blendv_pd(v00, vv0, al0));
            _mm256_storeu_pd(v_ + i + 4, _mm256_blendv_pd(v01, vv1, al1));
            const unsigned alb = (unsigned)(_mm256_movemask_pd(al0) | _mm256_movemask_pd(al1) << 4);
            _mm_storeu_si128((__m128i *)(hc_ + i), _mm_blendv_epi8(c0, cn, bits16(alb)));
        }
        *bits++ = (uint8_t)spk;
        _mm256_storeu_si256((__m256i *)out, _mm256_permutevar8x32_epi32(lane, _mm256_load_si256((const __m256i *)COMPRESS8.idx[spk])));
        out += __builtin_popcount(spk);
        lane = _mm256_add_epi32(lane, EIGHT);
        // the filter: x * fdecay, + 1 where spiking
        __m256d x0 = _mm256_mul_pd(_mm256_loadu_pd(fx + i), FD), x1 = _mm256_mul_pd(_mm256_loadu_pd(fx + i + 4), FD);
        x0 = _mm256_blendv_pd(x0, _mm256_add_pd(x0, ONE), s0);
        x1 = _mm256_blendv_pd(x1, _mm256_add_pd(x1, ONE), s1);
        _mm256_storeu_pd(fx + i, x0);
        _mm256_storeu_pd(fx + i + 4, x1);
        const bool last = i + 8 > tail;
        if (OUT == 2) {
            _mm256_stream_pd(frow + i, x0);
            _mm256_stream_pd(frow + i + 4, x1);
        }
        if (OUT == 1) {
            if (last) {
                const __m256i L = _mm256_set_epi64x(3, 2, 1, 0);
                const int64_t c_ = tail - i;
                _mm256_maskstore_pd(frow + i, _mm256_cmpgt_epi64(_mm256_set1_epi64x(c_), L), x0);
                _mm256_maskstore_pd(frow + i + 4, _mm256_cmpgt_epi64(_mm256_set1_epi64x(c_ - 4), L), x1);
            } else {
                _mm256_storeu_pd(frow + i, x0);
                _mm256_storeu_pd(frow + i + 4, x1);
            }
        }
        if (RASTER) {
            const uint64_t b8 = SPIKE_BYTES.b[spk];
            if (last)
                __builtin_memcpy(srow + i, &b8, (size_t)(tail - i));
            else
                __builtin_memcpy(srow + i, &b8, 8);
        }
    }
    return out - out0;
}
struct BeeAvx2 {
    template <bool ALL, int OUT, bool RASTER>
    static int64_t run(const LoopArgs &a) { return bee_avx2_body<ALL, OUT, RASTER>(a); }
};
static int64_t bee_avx2_fused(const LoopArgs &a) { return bee_fused<BeeAvx2>(a); }

__attribute__((target("avx2"), flatten)) static void bee_avx2(const LoopArgs &a) { bee_body<4>(a); }
__attribute__((target("avx2"), flatten)) static void exact_avx2(const LoopArgs &a) { exact_body<4>(a); }
__attribute__((target("avx2"), flatten)) static void b14_avx2(const LoopArgs &a) { b14_body<4>(a); }
__attribute__((target("avx2"), flatten)) static void spinnaker_avx2(const LoopArgs &a) { spinnaker_body<4>(a); }
__attribute__((flatten)) static void bee_sse2(const LoopArgs &a) { bee_body<2>(a); }
__attribute__((flatten)) static void exact_sse2(const LoopArgs &a) { exact_body<2>(a); }
__attribute__((flatten)) static void b14_sse2(const LoopArgs &a) { b14_body<2>(a); }
__attribute__((flatten)) static void spinnaker_sse2(const LoopArgs &a) { spinnaker_body<2>(a); }

// run a semantics' per-neuron loop on the chosen ISA and leave this step's spike list in `spikes`
template <class F8, class F4, class F2>
static LSM_INLINE void run_loop(int isa, const LoopArgs &a, SpikeList &spikes, F8 f8, F4 f4, F2 f2, Trial &tr) {
    tr.bits_ok = isa == 2;
    if (isa == 2) {
        spikes.cnt = f8(a);
        return;
    }
    if (isa == 1)
        f4(a);
    else
        f2(a);
    tr.collect_spikes_public();
}

static std::atomic<int> g_isa{-1};  // -1 not chosen yet, 0 sse2, 1 avx2, 2 avx512 (avx2 + AVX-512 F/DQ/VL/BW)

static int best_isa() {
    __builtin_cpu_init();
    // level 2 code also uses AVX-512 VL/BW and BMI2 (every CPU with AVX-512 DQ has them; checked anyway)
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
        __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("avx2"))
        return 2;
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? 1 : 0;
}

int isa_level() {
    int v = g_isa.load(std::memory_order_relaxed);
    if (v < 0) {
        v = best_isa();
        g_isa.store(v);
    }
    return v;
}

void store_fence() { _mm_sfence(); }

bool set_isa(int level) {
    if (level < 0) {
        g_isa.store(best_isa());
        return true;
    }
    if (level > 2 || level > best_isa()) return false;
    g_isa.store(level);
    return true;
}

LoopArgs Trial::loop_args(const double *nz, double *frow, bool *srow) {
    LoopArgs a;
    a.np = padded(M->n);
    a.nrow = M->n;
    a.v = v.data();
    a.t = timer.data();
    a.ie = pie();
    a.ii = pii();
    a.io = ioff.data();
    a.nz = nz;
    a.vr = vr.data();
    a.tr = M->tref.data();
    a.hc = hold.data();
    a.hn = M->holdn.data();
    a.ib = M->inh_bits.data();
    a.he = M->hold_e;
    a.hi = M->hold_i;
    a.am = amask.data();
    a.sf = sflag.data();
    a.rbe = a.rbi = nullptr;
    a.c = M->c.data();
    a.vth = M->v_thresh;
    a.vrest = M->v_rest;
    a.dt = M->dt;
    a.spk_out = spikes.buf.data();
    a.smask = smask.data();
    a.all_alive = all_alive;
    a.fx = fx.data();
    a.frow = frow;
    a.srow = srow;
    a.fdecay = M->fdecay;
    return a;
}

// the spiking lanes' offsets of each 4-lane mask (bit q = lane q), packed to the front, and their count
struct Compress4 {
    alignas(16) int32_t idx[16][4];
    int cnt[16];
    Compress4() {
        for (int m = 0; m < 16; ++m) {
            int c = 0;
            for (int q = 0; q < 4; ++q) idx[m][q] = 0;
            for (int q = 0; q < 4; ++q)
                if (m >> q & 1) idx[m][c++] = q;
            cnt[m] = c;
        }
    }
};
static const Compress4 COMPRESS4;

// the same list as the scalar loop (the flags are 0 or all ones): 4 flags per step, their indices written
// 4 at a time (the lanes past the count are overwritten by the next store; out has padded(n) entries and i
// + 4 <= padded(n))
__attribute__((target("avx2"))) static int64_t collect_avx2(const int64_t *__restrict f, int64_t np_,
                                                             int32_t *__restrict out) {
    int64_t cnt = 0;
    for (int64_t i = 0; i < np_; i += 4) {
        const int m = _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_loadu_si256((const __m256i *)(f + i))));
        const __m128i ix = _mm_add_epi32(_mm_set1_epi32((int32_t)i), _mm_load_si128((const __m128i *)COMPRESS4.idx[m]));
        _mm_storeu_si128((__m128i *)(out + cnt), ix);
        cnt += COMPRESS4.cnt[m];
    }
    return cnt;
}

void Trial::collect_spikes() {
    const int64_t np_ = padded(M->n);
    int32_t *out = spikes.buf.data();
    const int64_t *f = sflag.data();
    static_assert(VW % 4 == 0, "collect_avx2 takes 4 lanes at a time");
    if (isa_level() >= 1) {
        spikes.cnt = collect_avx2(f, np_, out);
        return;
    }
    int64_t cnt = 0;
    for (int64_t i = 0; i < np_; ++i) {
        out[cnt] = (int32_t)i;
        cnt += f[i] & 1;
    }
    spikes.cnt = cnt;
}

// "bee" (lsmarm.params; the author's Bee simulator, BEE/src/BEE.c), with the constants de = 1 - dt/tau_syn_E, di = 1 - dt/tau_syn_I,
// kc = dt/cm, km = dt/tau_m:
//   ie *= de; ii *= di; deliver previous spikes; ie += input;
//   per neuron: spike if v >= v_thresh (v = v_reset_i, timer = tau_refrac_i); if timer > 0 v = v_reset_i
//   else v = v + ((ie + ii + i_offset + noise) * kc + (v_rest - v) * km); clamp [-v_thresh, v_thresh];
//   timer = max(timer, 0) - dt (the loops count the timer's holds instead, the same steps: Model::hold_e).
//   A dead neuron keeps v and timer and never spikes. (The decay of line 1
//   is applied at the end of the previous step's loop, so between steps ie and ii hold decayed values.)
bool Trial::step_bee(const int64_t *active, const double *nz, double *frow, bool *srow) {
    // ie, ii arrive already decayed by the previous step's loop (zero at the start: 0 * de = 0)
    deliver_list(spikes.begin(), spikes.size(), 0);
    LoopArgs a = loop_args(nz, frow, srow);
    // this step's input is added in its own pass: fused into the AVX-512 loop (a range test per input
    // group and block) it made the loop slower than the dense adds (measured, round 2)
    add_input(active, pie());
    // the fused AVX-512 loop takes tref by type; a model whose tref is not (one from outside a
    // LiquidSpec) runs the AVX2 loop and the passes after it (the ISA read once: lsm_set_isa may
    // switch it meanwhile)
    const int isa = isa_level();
    if (isa == 1 && M->tref_typed) {  // the fused AVX2 loop
        spikes.cnt = bee_avx2_fused(a);
        bits_ok = true;
        return true;
    }
    run_loop(isa == 2 && !M->tref_typed ? 1 : isa, a, spikes, bee_avx512, bee_avx2, bee_sse2, *this);
    return bits_ok;  // the fused loops fed the filter and wrote srow
}

// "exact": c = [Pmm, Pme, Pmi, Pmc, Pee, Pii] (exact propagators over dt, native.step_constants):
//   per neuron: if held (timer > 0): v stays, the hold ends; else
//     v = v_rest + (v - v_rest) Pmm + ie Pme + ii Pmi + (i_offset + noise) Pmc, spike if v > v_thresh;
//   ie *= Pee; ii *= Pii;
//   deliver (Brian schedule: synapses after thresholds): for d = dmax..0 the spikes of step k - d,
//   ascending pre, synapses of delay d in creation order (STP at delivery time t = k dt);
//   ie += input; reset spiking neurons (redrawn or fixed v_reset) and hold them one step.
//   A dead neuron is not updated at all.
void Trial::step_exact(const int64_t *active, const double *nz) {
    const Model &m = *M;
    const int64_t n = m.n;
    double *pv = v.data(), *pt = timer.data();
    LoopArgs a = loop_args(nz, nullptr, nullptr);
    if (m.b14) {
        // Brian 1.4 as it ran (lsmarm.params): b14_body, t = k b14_dt (s)
        a.ts = (double)k * m.b14_dt;
        a.gap = m.b14_gap;
        run_loop(isa_level(), a, spikes, b14_avx512, b14_avx2, b14_sse2, *this);
    } else {
        run_loop(isa_level(), a, spikes, exact_avx512, exact_avx2, exact_sse2, *this);
    }
    if (m.dmax == 0) {
        if (m.stp)
            deliver_stp(spikes.begin(), spikes.size(), 0);
        else
            deliver_list(spikes.begin(), spikes.size(), 0);
    } else {
        hist[k % m.d1].assign(spikes.begin(), spikes.end());
        for (int d = m.dmax; d >= 0; --d) {
            if (k - d < 0) continue;
            const std::vector<int32_t> &h = hist[(k - d) % m.d1];
            if (m.stp)
                deliver_stp(h.data(), (int64_t)h.size(), d);
            else
                deliver_list(h.data(), (int64_t)h.size(), d);
        }
    }
    add_input(active, pie());
    if (m.reset_redraw && m.b14) {
        // one value per step for every neuron that spiked in it (Brian 1.4's StringReset): the step's draw
        // for neuron 0
        if (spikes.size() > 0) {
            const double r = resets ? resets[std::min(k, reset_rows - 1) * n]
                                    : m.vr_lo + (m.vr_hi - m.vr_lo) * u53(wy_at(kr, (uint64_t)k * (uint64_t)n));
            for (int32_t i : spikes) pv[i] = r;
        }
        return;
    }
    if (m.b14) {
        const double *pvr = vr.data();
        for (int32_t i : spikes) pv[i] = pvr[i];
        return;
    }
    if (m.reset_redraw) {
        if (resets) {
            const double *row = resets + std::min(k, reset_rows - 1) * n;
            for (int32_t i : spikes) pv[i] = row[i];
        } else {
            const uint64_t base = (uint64_t)k * (uint64_t)n;
            const double lo = m.vr_lo, span = m.vr_hi - m.vr_lo;
            for (int32_t i : spikes) pv[i] = lo + span * u53(wy_at(kr, base + (uint64_t)i));
        }
    } else {
        const double *pvr = vr.data();
        for (int32_t i : spikes) pv[i] = pvr[i];
    }
    for (int32_t i : spikes) pt[i] = 1.0;
}

// "spinnaker" (float64 model of sPyNNaker 7.4.1 IF_curr_exp; lsmarm.params): c = [exp_TC, R, init_e,
// init_i, decay_e, decay_i]; tref in ticks:
//   per neuron: isyn += ring[k] * init; if timer <= 0: I = ie + ii + i_offset + noise,
//   alpha = I R + v_rest, v = alpha - exp_TC (alpha - v) else timer -= 1; spike if v >= v_thresh
//   (v = v_reset_i, timer = T_refract); isyn *= decay.
//   Spikes of tick k land in ring slot k + d (d >= 1); this step's input lands at k + 1 (a source
//   spike sent at tick k with delay 1). A dead neuron is not updated at all.
void Trial::step_spinnaker(const int64_t *active, const double *nz) {
    const Model &m = *M;
    const int64_t np_ = padded(m.n);
    LoopArgs a = loop_args(nz, nullptr, nullptr);
    a.rbe = rbe.data() + (size_t)(k % R) * np_;
    a.rbi = rbi.data() + (size_t)(k % R) * np_;
    run_loop(isa_level(), a, spikes, spinnaker_avx512, spinnaker_avx2, spinnaker_sse2, *this);
    for (int32_t p : spikes) {
        double *rb = m.inh[p] ? rbi.data() : rbe.data();
        for (int d = 1; d <= m.dmax; ++d) {
            const int64_t b = (int64_t)p * m.d1 + d;
            double *slot = rb + (size_t)((k + d) % R) * np_;
            for (int64_t s = m.start[b]; s < m.start[b + 1]; ++s) slot[m.post[s]] += w[s];
        }
    }
    add_input(active, rbe.data() + (size_t)((k + 1) % R) * np_);
}

// ------------------------------------------------------------------------------------------------
// benchmark floor

template <int W>
static LSM_INLINE void floor_pass_body(int64_t np, double *__restrict v, uint16_t *__restrict t, double *__restrict ie,
                                       double *__restrict ii, const double *__restrict io, const double *__restrict nz,
                                       const double *__restrict vr) {
    typedef Lane<W> L;
    typedef typename L::d d;
    const d DE = L::bc(1.0 / 3.0), DI = L::bc(2.0 / 3.0), KC = L::bc(1.0 / 15.0), KM = L::bc(1.0 / 15.0);
    for (int64_t i = 0; i < np; i += W) {
        const d e = L::ld(ie + i), h = L::ld(ii + i), v0 = L::ld(v + i);
        L::st(v + i, v0 + ((e + h + L::ld(io + i) + L::ld(nz + i)) * KC + (L::ld(vr + i) - v0) * KM));
        for (int j = 0; j < W; ++j) t[i + j] = (uint16_t)((t[i + j] >> 1) + 1);  // the hold counts (uint16)
        L::st(ie + i, e * DE);
        L::st(ii + i, h * DI);
    }
}
__attribute__((target("avx512f,avx512dq,avx512vl,avx2"), flatten)) static void floor_pass_avx512(
    int64_t np, double *v, uint16_t *t, double *ie, double *ii, const double *io, const double *nz, const double *vr) {
    floor_pass_body<8>(np, v, t, ie, ii, io, nz, vr);
}
__attribute__((target("avx2"), flatten)) static void floor_pass_avx2(int64_t np, double *v, uint16_t *t, double *ie,
                                                                     double *ii, const double *io, const double *nz,
                                                                     const double *vr) {
    floor_pass_body<4>(np, v, t, ie, ii, io, nz, vr);
}
static void floor_pass_sse2(int64_t np, double *v, uint16_t *t, double *ie, double *ii, const double *io,
                            const double *nz, const double *vr) {
    floor_pass_body<2>(np, v, t, ie, ii, io, nz, vr);
}

double floor_trial(int64_t n, int64_t steps, uint64_t seed, double sigma, int noise_rows) {
    const int64_t np_ = padded(n);
    const uint64_t kn = stream_key(seed, DOMAIN_NOISE), kx = stream_key(seed, DOMAIN_EXTRA);
    avec<double> v(np_, 14.0), ie(np_, 0.5), ii(np_, -0.5), io(np_, 14.0), vr(np_, 14.0);
    avec<uint16_t> t(np_, 0);
    const int R = std::max(1, std::min(noise_rows, NOISE_ROWS));
    avec<double> nbuf((size_t)R * np_, 0.0);
    const int isa = isa_level();
    for (int64_t k = 0; k < steps; ++k) {
        if (k % R == 0) gauss_rows(kn, kx, (uint64_t)k, std::min<int64_t>(R, steps - k), n, np_, sigma, nbuf.data());
        const double *nz = nbuf.data() + (k % R) * np_;
        if (isa == 2)
            floor_pass_avx512(np_, v.data(), t.data(), ie.data(), ii.data(), io.data(), nz, vr.data());
        else if (isa == 1)
            floor_pass_avx2(np_, v.data(), t.data(), ie.data(), ii.data(), io.data(), nz, vr.data());
        else
            floor_pass_sse2(np_, v.data(), t.data(), ie.data(), ii.data(), io.data(), nz, vr.data());
    }
    double chk = 0.0;
    for (int64_t i = 0; i < n; ++i) chk += v[i] + t[i];
    return chk;
}

// ------------------------------------------------------------------------------------------------
// closed loop

// numpy's argmin |grid - value| (first on ties) over a group's grid; NaN -> -1; inf as nan_to_num
int64_t encode_index(const double *grid, int64_t M, bool sorted, double value) {
    if (std::isnan(value)) return -1;
    if (std::isinf(value)) value = value > 0 ? std::numeric_limits<double>::max() : -std::numeric_limits<double>::max();
    if (!sorted) {
        int64_t best = 0;
        double bd = std::fabs(grid[0] - value);
        for (int64_t i = 1; i < M; ++i) {
            const double d = std::fabs(grid[i] - value);
            if (d < bd) {
                bd = d;
                best = i;
            }
        }
        return best;
    }
    // |grid[i] - value| is non-increasing left of the first grid >= value and non-decreasing from it.
    // That index p (std::lower_bound's) is found from a guess by linear interpolation between the
    // ends, then corrected step by step: exact for any sorted grid, O(1) for an evenly spaced one.
    int64_t p;
    const double lo = grid[0], hi = grid[M - 1];
    if (M > 2 && hi > lo && value > lo && value <= hi) {
        p = (int64_t)((value - lo) / (hi - lo) * (double)(M - 1));
        p = std::min<int64_t>(std::max<int64_t>(p, 0), M - 1);
        while (p < M && grid[p] < value) ++p;
        while (p > 0 && grid[p - 1] >= value) --p;
    } else {
        p = std::lower_bound(grid, grid + M, value) - grid;
    }
    int64_t best;
    double bd;
    if (p == M) {
        best = M - 1;
        bd = std::fabs(grid[best] - value);
    } else if (p == 0) {
        return 0;
    } else {
        const double dl = std::fabs(grid[p - 1] - value), dr = std::fabs(grid[p] - value);
        if (dr < dl) return p;
        best = p - 1;
        bd = dl;
    }
    while (best > 0 && std::fabs(grid[best - 1] - value) == bd) --best;
    return best;
}

// The readout dot products of one liquid over its filter's read x (Trial::fx):
// acc[8 j + l] = fma(x_i, C[j ldc + off + i], acc[8 j + l]) for the neurons with (off + i) % 8 == l, in
// ascending i (8 interleaved partial sums per output, combined ((a0 + a1) + (a2 + a3)) + ((a4 + a5) +
// (a6 + a7)) by dot_combine). Fused multiply-adds are rounded once, exactly as IEEE says, so every ISA
// gives the same sums (the SSE2 fallback through libm's fma). Neurons that never spiked have x = 0
// and add exact zeros (a sum that starts at +0 is unchanged by +-0).
constexpr int DOTW = 8;

static inline double dot_combine(const double *a) {
    return ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
}

static LSM_INLINE void dot_scalar(const double *x, const double *C, int64_t ldc, int J, int64_t i0, int64_t i1,
                                  int64_t off, double *acc) {
    for (int64_t i = i0; i < i1; ++i) {
        const int64_t gi = off + i;
        double *a = acc + (gi & (DOTW - 1));
        for (int j = 0; j < J; ++j) a[DOTW * j] = __builtin_fma(x[i], C[(size_t)j * ldc + gi], a[DOTW * j]);
    }
}

// first neuron whose global index is a multiple of 8
static inline int64_t dot_head(int64_t off, int64_t n) { return std::min<int64_t>((DOTW - (off & (DOTW - 1))) & (DOTW - 1), n); }

// partial sums 0-3 and 4-7 in two 4-lane registers per output
template <int J>
__attribute__((target("avx2,fma"))) static void dot_avx2(const double *x, const double *C, int64_t ldc, int64_t n,
                                                     int64_t off, double *acc) {
    const int64_t i0 = dot_head(off, n);
    dot_scalar(x, C, ldc, J, 0, i0, off, acc);
    const int64_t i1 = i0 + (n - i0) / 8 * 8;
    __m256d A[J], B[J];
    for (int j = 0; j < J; ++j) {
        A[j] = _mm256_loadu_pd(acc + DOTW * j);
        B[j] = _mm256_loadu_pd(acc + DOTW * j + 4);
    }
    const double *Cg = C + off;
    for (int64_t i = i0; i < i1; i += 8) {
        const __m256d ra = _mm256_loadu_pd(x + i), rb = _mm256_loadu_pd(x + i + 4);
        for (int j = 0; j < J; ++j) {
            A[j] = _mm256_fmadd_pd(ra, _mm256_loadu_pd(Cg + (size_t)j * ldc + i), A[j]);
            B[j] = _mm256_fmadd_pd(rb, _mm256_loadu_pd(Cg + (size_t)j * ldc + i + 4), B[j]);
        }
    }
    for (int j = 0; j < J; ++j) {
        _mm256_storeu_pd(acc + DOTW * j, A[j]);
        _mm256_storeu_pd(acc + DOTW * j + 4, B[j]);
    }
    dot_scalar(x, C, ldc, J, i1, n, off, acc);
}

// one 8-lane register per output: one dependent add per 8 neurons
template <int J>
__attribute__((target("avx512f,avx512dq,avx512vl,avx2"))) static void dot_avx512(const double *x, const double *C,
                                                                                int64_t ldc, int64_t n, int64_t off,
                                                                                double *acc) {
    const int64_t i0 = dot_head(off, n);
    dot_scalar(x, C, ldc, J, 0, i0, off, acc);
    const int64_t i1 = i0 + (n - i0) / 8 * 8;
    __m512d A[J];
    for (int j = 0; j < J; ++j) A[j] = _mm512_loadu_pd(acc + DOTW * j);
    const double *Cg = C + off;
    for (int64_t i = i0; i < i1; i += 8) {
        const __m512d r = _mm512_loadu_pd(x + i);
        for (int j = 0; j < J; ++j) A[j] = _mm512_fmadd_pd(r, _mm512_loadu_pd(Cg + (size_t)j * ldc + i), A[j]);
    }
    for (int j = 0; j < J; ++j) _mm512_storeu_pd(acc + DOTW * j, A[j]);
    dot_scalar(x, C, ldc, J, i1, n, off, acc);
}

static void readout_dot(const double *x, const double *C, int64_t ldc, int J, int64_t n, int64_t off, double *acc) {
    const int isa = isa_level();
    if (isa >= 1 && J >= 1 && J <= 8) {
        switch (J) {
#define LSM_DOT_CASE(JJ)                                                  \
    case JJ:                                                              \
        if (isa == 2) return dot_avx512<JJ>(x, C, ldc, n, off, acc); \
        return dot_avx2<JJ>(x, C, ldc, n, off, acc);
            LSM_DOT_CASE(1)
            LSM_DOT_CASE(2)
            LSM_DOT_CASE(3)
            LSM_DOT_CASE(4)
            LSM_DOT_CASE(5)
            LSM_DOT_CASE(6)
            LSM_DOT_CASE(7)
            LSM_DOT_CASE(8)
#undef LSM_DOT_CASE
        }
    }
    dot_scalar(x, C, ldc, J, 0, n, off, acc);
}

void readout_dots(const double *x, const double *C, int J, int64_t n, double *out) {
    std::vector<double> acc((size_t)J * DOTW, 0.0);
    readout_dot(x, C, n, J, n, 0, acc.data());
    for (int j = 0; j < J; ++j) out[j] = dot_combine(acc.data() + DOTW * j);
}

// The closed loop's steps over any kind of liquid: Ls gives n(l), advance(l, active, spikes row), fx(l) (the
// filter read after the step) and check() (every liquid's state, NonFinite on the first non-finite)
template <class Ls>
static void closed_loop_steps(const ClosedLoop &cl, Ls &liqs, double *command, double *outputs,
                              const std::vector<uint8_t *> &spikes, int64_t check_every) {
    const int L = cl.L, J = cl.J;
    const bool mono = cl.mode == MONOLITHIC;
    const int n_out = mono ? 1 : L;
    std::vector<double> cmd(cl.start), out((size_t)L * J, 0.0), fb((size_t)L * J);
    std::vector<int64_t> active((size_t)L * J);
    std::vector<double> acc((size_t)J * DOTW);
    for (int j = 0; j < J; ++j) command[j] = cl.start[j];
    for (int l = 0; l < L; ++l)
        for (int j = 0; j < J; ++j) fb[(size_t)l * J + j] = cl.start[j];
    int n_alive = 0;
    for (int l = 0; l < L; ++l) n_alive += cl.alive[l] ? 1 : 0;
    int64_t since = 0;  // steps since the last state check
    for (int64_t k = 0; k < cl.steps; ++k) {
        if (mono) std::fill(acc.begin(), acc.end(), 0.0);
        int64_t gbase = 0;  // monolithic: global neuron offset of liquid l
        for (int l = 0; l < L; ++l) {
            const int64_t n = liqs.n(l);
            const double *f = fb.data() + (size_t)l * J;
            int64_t *act = active.data() + (size_t)l * J;
            for (int j = 0; j < J; ++j)
                act[j] = j * cl.M + encode_index(cl.grid.data() + (size_t)j * cl.M, cl.M, cl.grid_sorted,
                                                 (f[j] - cl.bias[j]) / cl.range[j]);
            for (int j = 0; j < J; ++j)
                if (act[j] < j * cl.M) act[j] = -1;
            // step the liquid, feed its filter (the read at t = k dt), write its spikes row
            liqs.advance(l, act, spikes[l] ? spikes[l] + (size_t)k * n : nullptr);
            // the readout dot product (8 interleaved partial sums per output, see dot_scalar)
            if (!mono) std::fill(acc.begin(), acc.end(), 0.0);
            if (mono && !cl.alive[l]) {  // a disconnected column's block of the state is zero
                gbase += n;
                continue;
            }
            const double *C = cl.coef[mono ? 0 : l].data();
            const int64_t off = mono ? gbase : 0, ldc = mono ? cl.n_total : n;
            readout_dot(liqs.fx(l), C, ldc, J, n, off, acc.data());
            if (!mono) {
                double *o = out.data() + (size_t)l * J;
                for (int j = 0; j < J; ++j) {
                    const double dot = dot_combine(acc.data() + DOTW * j);
                    o[j] = cl.bias[j] + (dot + cl.intercept[(size_t)l * J + j]) * cl.range[j];
                }
            }
            gbase += n;
        }
        if (mono) {
            for (int j = 0; j < J; ++j) {
                const double dot = dot_combine(acc.data() + DOTW * j);
                cmd[j] = cl.bias[j] + (dot + cl.intercept[j]) * cl.range[j];
                out[j] = cmd[j];
            }
        } else {
            for (int j = 0; j < J; ++j) {
                double s = 0.0;
                for (int l = 0; l < L; ++l)
                    if (cl.alive[l]) s += out[(size_t)l * J + j];
                cmd[j] = s / (double)n_alive;
            }
        }
        // the liquids' states every check_every steps and after the last (Trial::check_state), then this
        // step's outputs and command (a few values: every step); the checks out of line
        if (__builtin_expect(++since >= check_every || k + 1 == cl.steps, 0)) {
            since = 0;
            liqs.check();
        }
        if (__builtin_expect(!all_finite(out.data(), (int64_t)n_out * J) || !all_finite(cmd.data(), J), 0))
            throw_nonfinite_output(k, out.data(), n_out, J, mono, cmd.data());
        if (outputs) {
            double *row = outputs + (size_t)k * n_out * J;
            for (int l = 0; l < n_out; ++l)
                for (int j = 0; j < J; ++j)
                    row[(size_t)l * J + j] = out[(size_t)l * J + j];
        }
        for (int j = 0; j < J; ++j) command[(size_t)(k + 1) * J + j] = cmd[j];
        for (int l = 0; l < L; ++l)
            for (int j = 0; j < J; ++j)
                fb[(size_t)l * J + j] = (cl.mode == SERIAL || cl.mode == SINGLE) ? out[(size_t)l * J + j] : cmd[j];
    }
}

namespace {
// the kernel's own trials
struct TrialLiquids {
    std::vector<Trial> &t;
    int64_t n(int l) const { return t[l].M->n; }
    void advance(int l, const int64_t *act, uint8_t *srow) { t[l].advance(act, nullptr, reinterpret_cast<bool *>(srow)); }
    const double *fx(int l) const { return t[l].fx.data(); }
    void check() const { check_liquids(t); }
};
// any other liquid (the SpiNNaker emulator's cores): its state is checked by its own step
struct OtherLiquids {
    const std::vector<LoopLiquid *> &t;
    int64_t n(int l) const { return t[l]->size(); }
    void advance(int l, const int64_t *act, uint8_t *srow) { t[l]->advance(act, srow); }
    const double *fx(int l) const { return t[l]->read(); }
    void check() const {}
};
}  // namespace

void run_closed_loop(const ClosedLoop &cl, std::vector<Trial> &trials, double *command, double *outputs,
                     const std::vector<uint8_t *> &spikes, int64_t check_every) {
    TrialLiquids ls{trials};
    closed_loop_steps(cl, ls, command, outputs, spikes, check_every);
}

void run_closed_loop(const ClosedLoop &cl, const std::vector<LoopLiquid *> &liquids, double *command, double *outputs,
                     const std::vector<uint8_t *> &spikes) {
    OtherLiquids ls{liquids};
    closed_loop_steps(cl, ls, command, outputs, spikes, CHECK_EVERY);
}

// the arm's q'' (planar2dof._accel, the same operations in the same order)
static inline void arm_accel(const double *A, const double *q, const double *qd, const double *tau, double *acc) {
    const double L1 = A[0], LC1 = A[2], LC2 = A[3], M1 = A[4], M2 = A[5], I1 = A[6], I2 = A[7];
    const double c2 = std::cos(q[1]), s2 = std::sin(q[1]);
    const double m11 = I1 + I2 + M1 * (LC1 * LC1) + M2 * (L1 * L1 + LC2 * LC2 + 2 * L1 * LC2 * c2);
    const double m12 = I2 + M2 * (LC2 * LC2 + L1 * LC2 * c2);
    const double m22 = I2 + M2 * (LC2 * LC2);
    const double h = M2 * L1 * LC2 * s2;
    const double r1 = tau[0] + h * (qd[1] * qd[1] + 2 * qd[0] * qd[1]);
    const double r2 = tau[1] - h * (qd[0] * qd[0]);
    const double det = m11 * m22 - m12 * m12;
    acc[0] = (m22 * r1 - m12 * r2) / det;
    acc[1] = (m11 * r2 - m12 * r1) / det;
}

// one RK4 step of h s with the torque held (planar2dof._rk4_step)
static void arm_rk4(const double *A, double *q, double *v, const double *tau, double h) {
    double k1q[2], k1v[2], k2q[2], k2v[2], k3q[2], k3v[2], k4q[2], k4v[2], t[2], u[2];
    const double hh = 0.5 * h;
    for (int j = 0; j < 2; ++j) k1q[j] = v[j];
    arm_accel(A, q, v, tau, k1v);
    for (int j = 0; j < 2; ++j) {
        t[j] = q[j] + hh * k1q[j];
        u[j] = v[j] + hh * k1v[j];
        k2q[j] = u[j];
    }
    arm_accel(A, t, u, tau, k2v);
    for (int j = 0; j < 2; ++j) {
        t[j] = q[j] + hh * k2q[j];
        u[j] = v[j] + hh * k2v[j];
        k3q[j] = u[j];
    }
    arm_accel(A, t, u, tau, k3v);
    for (int j = 0; j < 2; ++j) {
        t[j] = q[j] + h * k3q[j];
        u[j] = v[j] + h * k3v[j];
        k4q[j] = u[j];
    }
    arm_accel(A, t, u, tau, k4v);
    const double h6 = h / 6;
    for (int j = 0; j < 2; ++j) {
        q[j] = q[j] + h6 * (k1q[j] + 2 * k2q[j] + 2 * k3q[j] + k4q[j]);
        v[j] = v[j] + h6 * (k1v[j] + 2 * k2v[j] + 2 * k3v[j] + k4v[j]);
    }
}

void run_torque_loop(const TorqueLoop &tl, Trial &T, double *command, double *states, uint8_t *spikes) {
    const int64_t n = T.M->n, M = tl.M;
    double fb[2] = {tl.start[0], tl.start[1]}, val[6];
    int64_t act[6];
    std::vector<double> acc((size_t)2 * DOTW);
    double q[2] = {tl.q0[0], tl.q0[1]}, v[2] = {tl.qd0[0], tl.qd0[1]};
    command[0] = tl.start[0];
    command[1] = tl.start[1];
    states[0] = q[0], states[1] = q[1], states[2] = v[0], states[3] = v[1];
    const double nan = std::numeric_limits<double>::quiet_NaN();
    int64_t since = 0;
    for (int64_t k = 0; k < tl.steps; ++k) {
        const double *tg = tl.targets.data() + 2 * std::min(k, tl.R - 1);
        val[0] = tg[0];
        val[1] = tg[1];
        // the author's teta[k - d]: for d > 0 the arm after step k - d (states[k - d + 1]), for d = 0 before step k
        const int64_t th = k - tl.delay + (tl.delay > 0 ? 1 : 0);
        val[2] = k >= tl.delay ? states[4 * th] : nan;
        val[3] = k >= tl.delay ? states[4 * th + 1] : nan;
        val[4] = fb[0];
        val[5] = fb[1];
        for (int g = 0; g < 6; ++g) {
            const int64_t i = encode_index(tl.grid.data() + (size_t)g * M, M, tl.grid_sorted, val[g]);
            act[g] = i < 0 ? -1 : g * M + i;
        }
        T.advance(act, nullptr, spikes ? reinterpret_cast<bool *>(spikes + (size_t)k * n) : nullptr);
        std::fill(acc.begin(), acc.end(), 0.0);
        readout_dot(T.fx.data(), tl.coef.data(), n, 2, n, 0, acc.data());
        double out[2];
        for (int j = 0; j < 2; ++j)
            out[j] = tl.bias[j] + (dot_combine(acc.data() + DOTW * j) + tl.intercept[j]) * tl.range[j];
        if (__builtin_expect(++since >= CHECK_EVERY || k + 1 == tl.steps, 0)) {
            since = 0;
            T.check_state();
        }
        if (__builtin_expect(!all_finite(out, 2), 0)) throw_nonfinite_output(k, out, 1, 2, false, out);
        command[2 * (k + 1)] = out[0];
        command[2 * (k + 1) + 1] = out[1];
        fb[0] = out[0];
        fb[1] = out[1];
        if (k > 0)
            for (int s = 0; s < tl.substeps; ++s) arm_rk4(tl.arm, q, v, out, tl.h);
        double *st = states + 4 * (k + 1);
        st[0] = q[0], st[1] = q[1], st[2] = v[0], st[3] = v[1];
        if (__builtin_expect(!all_finite(st, 4), 0)) {
            for (int j = 0; j < 4; ++j)
                if (!std::isfinite(st[j])) throw NonFinite(k, "state", j, st[j]);
        }
    }
}

// ------------------------------------------------------------------------------------------------

// Workers that stay between calls (starting threads cost 70-180 us per batch call, 1-2 % of an
// 8-trial batch). The pool is created on first use and never destroyed (its threads sleep on a
// condition variable until the process ends). A forked child has none of the parent's threads: it
// drops the pool (pthread_atfork) and makes its own. A call made while the pool is busy (another
// Python thread, or a nested call) starts its own threads as before.
namespace {
struct Pool {
    std::mutex mu;
    std::condition_variable wake, done;
    std::vector<std::thread> threads;
    const std::function<void()> *job = nullptr;
    uint64_t gen = 0;  // job number
    int want = 0;      // workers 0 .. want - 1 take part in job `gen`
    int running = 0;   // of them, still working
    std::atomic<bool> busy{false};

    void worker(int id) {
        uint64_t seen = 0;
        std::unique_lock<std::mutex> lk(mu);
        for (;;) {
            wake.wait(lk, [&] { return gen != seen; });
            seen = gen;
            if (id >= want) continue;
            const std::function<void()> *f = job;
            lk.unlock();
            (*f)();
            lk.lock();
            if (--running == 0) done.notify_all();
        }
    }
    void run(int helpers, const std::function<void()> &work) {
        {
            std::lock_guard<std::mutex> g(mu);
            while ((int)threads.size() < helpers) {
                const int id = (int)threads.size();
                threads.emplace_back([this, id] { worker(id); });
            }
            job = &work;
            want = helpers;
            running = helpers;
            ++gen;
        }
        wake.notify_all();
        work();  // the calling thread is a worker too
        std::unique_lock<std::mutex> lk(mu);
        done.wait(lk, [&] { return running == 0; });
        job = nullptr;
    }
};
std::atomic<Pool *> g_pool{nullptr};
void drop_pool_in_child() { g_pool.store(nullptr); }  // the parent's threads are not in the child
Pool *pool() {
    Pool *p = g_pool.load();
    if (p) return p;
    static std::once_flag atfork;
#ifndef _WIN32
    std::call_once(atfork, [] { pthread_atfork(nullptr, nullptr, drop_pool_in_child); });
#endif
    Pool *fresh = new Pool();
    if (!g_pool.compare_exchange_strong(p, fresh)) {
        delete fresh;
        return p;
    }
    return fresh;
}
}  // namespace

void parallel_for(int64_t n, int threads, const std::function<void(int64_t)> &fn) {
    if (threads <= 1 || n <= 1) {
        for (int64_t i = 0; i < n; ++i) fn(i);
        return;
    }
    const int nt = (int)std::min<int64_t>(threads, n);
    std::atomic<int64_t> next{0};
    std::exception_ptr err;
    std::mutex mu;
    const std::function<void()> work = [&]() {
        for (;;) {
            const int64_t i = next.fetch_add(1);
            if (i >= n) return;
            try {
                fn(i);
            } catch (...) {
                std::lock_guard<std::mutex> g(mu);
                if (!err) err = std::current_exception();
                next.store(n);
                return;
            }
        }
    };
    Pool *p = pool();
    if (!p->busy.exchange(true)) {
        p->run(nt - 1, work);
        p->busy.store(false);
    } else {  // nt - 1 threads of its own; the calling thread is the last worker
        std::vector<std::thread> own;
        own.reserve(nt - 1);
        for (int t = 0; t < nt - 1; ++t) own.emplace_back(work);
        work();
        for (auto &th : own) th.join();
    }
    if (err) std::rethrow_exception(err);
}

}  // namespace lsm
