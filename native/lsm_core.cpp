// LSM simulator core: the step semantics of lsmarm.params, written once for every entry point
// (per-step, whole trial, closed loop, batches). The readable numpy twins are in
// tests/reference_steppers.py; both must change together.
#include "lsm.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace lsm {

// ------------------------------------------------------------------------------------------------
// ziggurat tables (256 layers of area V; layer 0 is the base strip plus the tail beyond R)

static double zf(double x) { return std::exp(-0.5 * x * x); }

Ziggurat::Ziggurat() {
    const double R = 3.6541528853610088, V = 4.92867323399e-3;
    r = R;
    x[0] = V / zf(R);
    x[1] = R;
    for (int i = 1; i < 255; ++i) x[i + 1] = std::sqrt(-2.0 * std::log(V / x[i] + zf(x[i])));
    x[256] = 0.0;
    for (int i = 0; i <= 256; ++i) f[i] = zf(x[i]);
    f[256] = 1.0;
    for (int i = 0; i < 256; ++i) {
        w[i] = x[i] * 0x1.0p-52;
        k[i] = (uint64_t)(x[i + 1] / x[i] * 0x1.0p52);
    }
}

const Ziggurat ZIG;

double gauss_slow(uint64_t kx, uint64_t n, uint64_t r) {
    const uint64_t base = n * 64;
    uint64_t j = 0;
    for (;;) {
        const unsigned idx = (unsigned)(r & 0xff);
        const bool neg = (r & 0x100) != 0;
        const uint64_t rabs = r >> 12;
        const double x = (double)(int64_t)rabs * ZIG.w[idx];
        if (rabs < ZIG.k[idx]) return neg ? -x : x;
        if (idx == 0) {
            for (;;) {
                const double xx = -std::log1p(-u53(wy_at(kx, base + j++))) / ZIG.r;
                const double yy = -std::log1p(-u53(wy_at(kx, base + j++)));
                if (yy + yy > xx * xx) return neg ? -(ZIG.r + xx) : ZIG.r + xx;
            }
        }
        const double y = ZIG.f[idx] + u53(wy_at(kx, base + j++)) * (ZIG.f[idx + 1] - ZIG.f[idx]);
        if (y < zf(x)) return neg ? -x : x;
        r = wy_at(kx, base + j++);
    }
}

void fill_noise(uint64_t seed, int64_t step, int64_t n, double sigma, double *out) {
    const uint64_t kn = stream_key(seed, DOMAIN_NOISE), kx = stream_key(seed, DOMAIN_EXTRA);
    const uint64_t base = (uint64_t)step * (uint64_t)n;
    for (int64_t i = 0; i < n; ++i) out[i] = sigma * gauss_at(kn, kx, base + (uint64_t)i);
}

void fill_resets(uint64_t seed, int64_t step, int64_t n, double lo, double hi, double *out) {
    const uint64_t kr = stream_key(seed, DOMAIN_RESET);
    const uint64_t base = (uint64_t)step * (uint64_t)n;
    const double span = hi - lo;
    for (int64_t i = 0; i < n; ++i) out[i] = lo + span * u53(wy_at(kr, base + (uint64_t)i));
}

// ------------------------------------------------------------------------------------------------
// model

void Model::build(const int64_t *pre, const int64_t *post_, const double *w_, const int64_t *dsteps,
                  const double *U_, const double *D_, const double *F_, int64_t S) {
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
}

// ------------------------------------------------------------------------------------------------
// trial

void Trial::reset(const Model &model, const TrialConfig &cfg) {
    M = &model;
    const int64_t n = model.n, np_ = padded(n);
    k = 0;
    auto padcopy = [&](std::vector<double> &dst, const std::vector<double> &src) {
        dst.assign(np_, 0.0);
        std::copy(src.begin(), src.end(), dst.begin());
    };
    padcopy(v, cfg.v_init);
    padcopy(ioff, cfg.i_offset);
    padcopy(vr, cfg.v_reset);
    ie.assign(np_, 0.0);
    ii.assign(np_, 0.0);
    timer.assign(np_, 0.0);
    amask.assign(np_, 0);
    for (int64_t i = 0; i < n; ++i) amask[i] = (cfg.neuron_alive.empty() || cfg.neuron_alive[i]) ? -1 : 0;
    sflag.assign(np_, 0);
    if (cfg.synapse_alive.empty()) {
        w_eff.clear();
        w = model.w.data();
    } else {
        w_eff.resize(model.n_syn);
        for (int64_t p = 0; p < model.n_syn; ++p) w_eff[p] = cfg.synapse_alive[model.orig[p]] ? model.w[p] : 0.0;
        w = w_eff.data();
    }
    if (model.stp) {
        su = model.U;
        sx.assign(model.n_syn, 1.0);
        slast.assign(model.n_syn, -std::numeric_limits<double>::infinity());
    }
    spikes.clear();
    spikes.reserve(n);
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
    nbuf.assign(np_, 0.0);
    resets = cfg.resets;
    reset_rows = cfg.reset_rows;
    fm.assign(n, 0.0);
    fl.assign(n, -1);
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
    const uint64_t base = (uint64_t)k * (uint64_t)n;
    double *b = nbuf.data();
    const double s = sigma;
    for (int64_t i = 0; i < n; ++i) b[i] = s * gauss_at(kn, kx, base + (uint64_t)i);
    nz = b;
}

void Trial::add_input(const int64_t *active, double *target) {
    const Model &m = *M;
    for (int g = 0; g < m.G; ++g) {
        const int64_t a = active[g];
        if (a < 0) continue;
        const int64_t s0 = m.in_start[a], e = m.in_start[a + 1];
        const int64_t base = m.in_base[a];
        if (base >= 0) {  // targets base, base + 1, ...: a dense, vectorisable add (same sums)
            double *__restrict t = target + base;
            const double *__restrict w = m.in_w.data() + s0;
            const int64_t len = e - s0;
            for (int64_t j = 0; j < len; ++j) t[j] += w[j];
        } else {
            for (int64_t s = s0; s < e; ++s) target[m.in_post[s]] += m.in_w[s];
        }
    }
}

inline void Trial::deliver(int32_t pre, int d, double tnow) {
    const Model &m = *M;
    const int64_t b = (int64_t)pre * m.d1 + d;
    const int64_t s0 = m.start[b], s1 = m.start[b + 1];
    double *tgt = m.inh[pre] ? ii.data() : ie.data();
    if (!m.stp) {
        for (int64_t s = s0; s < s1; ++s) tgt[m.post[s]] += w[s];
        return;
    }
    for (int64_t s = s0; s < s1; ++s) {
        // Tsodyks-Markram, evaluated at delivery (FACTS sections 2 and 8)
        const double dtl = tnow - slast[s];
        const double Uu = m.U[s];
        double u = Uu + (su[s] - Uu) * std::exp(-dtl / m.F[s]);
        double x = 1.0 + (sx[s] - 1.0) * std::exp(-dtl / m.D[s]);
        tgt[m.post[s]] += w[s] * u * x;
        x = x * (1.0 - u);
        u = u + Uu * (1.0 - u);
        su[s] = u;
        sx[s] = x;
        slast[s] = tnow;
    }
}

void Trial::feed_filter() {
    const int64_t s = k;
    const double *E = M->ftab.data();
    for (int32_t i : spikes) {
        fm[i] = (fl[i] >= 0 ? fm[i] * E[s - fl[i]] : 0.0) + 1.0;
        fl[i] = s;
    }
}

void Trial::read_all(double *out) const {
    const int64_t s = k - 1;
    const int64_t n = M->n;
    const double *E = M->ftab.data();
    for (int64_t i = 0; i < n; ++i) out[i] = fl[i] >= 0 ? fm[i] * E[s - fl[i]] : 0.0;
}

void Trial::step(const int64_t *active) {
    const double *nz = nullptr;
    switch (M->sem) {
        case BEE:
            // noise is drawn for every neuron each step; drawing it first changes no value
            noise_row(nz);
            step_bee(active, nz);
            break;
        case EXACT:
            noise_row(nz);
            step_exact(active, nz);
            break;
        default:
            noise_row(nz);
            step_spinnaker(active, nz);
            break;
    }
    feed_filter();
    ++k;
}

// The per-neuron loops run on whole lanes of W doubles (GCC vector extensions), branch-free: spikes and
// holds are close to coin flips per neuron at these rates. Arrays are padded to a multiple of VW with
// dead lanes. Each loop has an AVX2 instance (W = 4) chosen at run time when the CPU has AVX2 and an
// SSE2 instance (W = 2): the same IEEE operations in the same order, hence the same bits (no FMA:
// -ffp-contract=off, and the avx2 target does not enable FMA instructions).

#define LSM_INLINE inline __attribute__((always_inline))

typedef double vd2 __attribute__((vector_size(16)));
typedef int64_t vm2 __attribute__((vector_size(16)));
typedef double vd4 __attribute__((vector_size(32)));
typedef int64_t vm4 __attribute__((vector_size(32)));
template <int W>
struct VT;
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
    static LSM_INLINE d bc(double x) {
        d r;
        for (int j = 0; j < W; ++j) r[j] = x;
        return r;
    }
};

struct LoopArgs {
    int64_t np;
    double *v, *t, *ie, *ii;
    const double *io, *nz, *vr, *tr;
    const int64_t *am;
    int64_t *sf;
    double *rbe, *rbi;  // spinnaker: this tick's ring slots
    const double *c;
    double vth, vrest, dt;
};

template <int W>
LSM_INLINE void bee_body(const LoopArgs &a) {
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d VTH = L::bc(a.vth), LO = L::bc(-a.vth), VREST = L::bc(a.vrest), DT = L::bc(a.dt), KC = L::bc(a.c[2]),
            KM = L::bc(a.c[3]), ZERO = L::bc(0.0), DE = L::bc(a.c[0]), DI = L::bc(a.c[1]);
    for (int64_t i = 0; i < a.np; i += W) {
        const m al = L::ldm(a.am + i);
        const d v0 = L::ld(a.v + i), r = L::ld(a.vr + i), t0 = L::ld(a.t + i);
        const m spk = (v0 >= VTH) & al;
        const d vi = spk ? r : v0;
        const d t = spk ? L::ld(a.tr + i) : t0;
        const d e = L::ld(a.ie + i), h = L::ld(a.ii + i);
        const d vn = vi + ((e + h + L::ld(a.io + i) + L::ld(a.nz + i)) * KC + (VREST - vi) * KM);
        // the next step's decay (line 1) done here, one pass fewer; same values when they are used
        L::st(a.ie + i, e * DE);
        L::st(a.ii + i, h * DI);
        const m held = t > ZERO;
        d vv = held ? r : vn;
        vv = vv < LO ? LO : vv;
        vv = vv > VTH ? VTH : vv;
        L::st(a.v + i, al ? vv : v0);
        L::st(a.t + i, al ? (held ? t : ZERO) - DT : t0);
        L::stm(a.sf + i, spk);
    }
}

template <int W>
LSM_INLINE void exact_body(const LoopArgs &a) {
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d PMM = L::bc(a.c[0]), PME = L::bc(a.c[1]), PMI = L::bc(a.c[2]), PMC = L::bc(a.c[3]), PEE = L::bc(a.c[4]),
            PII = L::bc(a.c[5]), VTH = L::bc(a.vth), VREST = L::bc(a.vrest), ZERO = L::bc(0.0);
    for (int64_t i = 0; i < a.np; i += W) {
        const m al = L::ldm(a.am + i);
        const d v0 = L::ld(a.v + i), e = L::ld(a.ie + i), h = L::ld(a.ii + i), t0 = L::ld(a.t + i);
        const d vn = VREST + (v0 - VREST) * PMM + e * PME + h * PMI + (L::ld(a.io + i) + L::ld(a.nz + i)) * PMC;
        const m held = t0 > ZERO;
        const d vi = (held | ~al) ? v0 : vn;
        const m spk = ~held & al & (vi > VTH);
        L::st(a.v + i, vi);
        L::st(a.t + i, al ? ZERO : t0);
        L::st(a.ie + i, al ? e * PEE : e);
        L::st(a.ii + i, al ? h * PII : h);
        L::stm(a.sf + i, spk);
    }
}

template <int W>
LSM_INLINE void spinnaker_body(const LoopArgs &a) {
    typedef Lane<W> L;
    typedef typename L::d d;
    typedef typename L::m m;
    const d ETC = L::bc(a.c[0]), RM = L::bc(a.c[1]), INITE = L::bc(a.c[2]), INITI = L::bc(a.c[3]),
            DECE = L::bc(a.c[4]), DECI = L::bc(a.c[5]), VTH = L::bc(a.vth), VREST = L::bc(a.vrest), ZERO = L::bc(0.0),
            ONE = L::bc(1.0);
    for (int64_t i = 0; i < a.np; i += W) {
        const m al = L::ldm(a.am + i);
        const d e0 = L::ld(a.ie + i), h0 = L::ld(a.ii + i);
        const d e = e0 + L::ld(a.rbe + i) * INITE, h = h0 + L::ld(a.rbi + i) * INITI;
        L::st(a.rbe + i, ZERO);
        L::st(a.rbi + i, ZERO);
        const d v0 = L::ld(a.v + i), t0 = L::ld(a.t + i);
        const d I = e + h + L::ld(a.io + i) + L::ld(a.nz + i);
        const d alpha = I * RM + VREST;
        const d vn = alpha - ETC * (alpha - v0);
        const m held = t0 > ZERO;
        d vi = held ? v0 : vn;
        d t = held ? t0 - ONE : t0;
        const m spk = (vi >= VTH) & al;
        vi = spk ? L::ld(a.vr + i) : vi;
        t = spk ? L::ld(a.tr + i) : t;
        L::st(a.v + i, al ? vi : v0);
        L::st(a.t + i, al ? t : t0);
        L::st(a.ie + i, al ? e * DECE : e0);
        L::st(a.ii + i, al ? h * DECI : h0);
        L::stm(a.sf + i, spk);
    }
}

__attribute__((target("avx2"))) static void bee_avx2(const LoopArgs &a) { bee_body<4>(a); }
__attribute__((target("avx2"))) static void exact_avx2(const LoopArgs &a) { exact_body<4>(a); }
__attribute__((target("avx2"))) static void spinnaker_avx2(const LoopArgs &a) { spinnaker_body<4>(a); }
static void bee_sse2(const LoopArgs &a) { bee_body<2>(a); }
static void exact_sse2(const LoopArgs &a) { exact_body<2>(a); }
static void spinnaker_sse2(const LoopArgs &a) { spinnaker_body<2>(a); }

static std::atomic<int> g_isa{-1};  // -1 not chosen yet, 0 sse2, 1 avx2

int isa_level() {
    int v = g_isa.load(std::memory_order_relaxed);
    if (v < 0) {
        __builtin_cpu_init();
        v = __builtin_cpu_supports("avx2") ? 1 : 0;
        g_isa.store(v);
    }
    return v;
}

bool set_isa(int level) {
    if (level < 0) {
        g_isa.store(-1);
        isa_level();
        return true;
    }
    __builtin_cpu_init();
    if (level == 1 && !__builtin_cpu_supports("avx2")) return false;
    g_isa.store(level ? 1 : 0);
    return true;
}

LoopArgs Trial::loop_args(const double *nz) {
    LoopArgs a;
    a.np = padded(M->n);
    a.v = v.data();
    a.t = timer.data();
    a.ie = ie.data();
    a.ii = ii.data();
    a.io = ioff.data();
    a.nz = nz;
    a.vr = vr.data();
    a.tr = M->tref.data();
    a.am = amask.data();
    a.sf = sflag.data();
    a.rbe = a.rbi = nullptr;
    a.c = M->c.data();
    a.vth = M->v_thresh;
    a.vrest = M->v_rest;
    a.dt = M->dt;
    return a;
}

void Trial::collect_spikes() {
    const int64_t np_ = padded(M->n);
    spikes.resize(np_);
    int32_t *out = spikes.data();
    const int64_t *f = sflag.data();
    int64_t cnt = 0;
    for (int64_t i = 0; i < np_; ++i) {
        out[cnt] = (int32_t)i;
        cnt += f[i] & 1;
    }
    spikes.resize(cnt);
}

// "bee" (FACTS section 1), with the constants de = 1 - dt/tau_syn_E, di = 1 - dt/tau_syn_I,
// kc = dt/cm, km = dt/tau_m:
//   ie *= de; ii *= di; deliver previous spikes; ie += input;
//   per neuron: spike if v >= v_thresh (v = v_reset_i, timer = tau_refrac_i); if timer > 0 v = v_reset_i
//   else v = v + ((ie + ii + i_offset + noise) * kc + (v_rest - v) * km); clamp [-v_thresh, v_thresh];
//   timer = max(timer, 0) - dt. A dead neuron keeps v and timer and never spikes. (The decay of line 1
//   is applied at the end of the previous step's loop, so between steps ie and ii hold decayed values.)
void Trial::step_bee(const int64_t *active, const double *nz) {
    // ie, ii arrive already decayed by the previous step's loop (zero at the start: 0 * de = 0)
    for (int32_t p : spikes) deliver(p, 0, 0.0);
    add_input(active, ie.data());
    const LoopArgs a = loop_args(nz);
    if (isa_level() == 1)
        bee_avx2(a);
    else
        bee_sse2(a);
    collect_spikes();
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
    const LoopArgs a = loop_args(nz);
    if (isa_level() == 1)
        exact_avx2(a);
    else
        exact_sse2(a);
    collect_spikes();
    double *pv = v.data(), *pt = timer.data();
    const double tnow = (double)k * m.dt;
    if (m.dmax == 0) {
        for (int32_t p : spikes) deliver(p, 0, tnow);
    } else {
        hist[k % m.d1] = spikes;
        for (int d = m.dmax; d >= 0; --d) {
            if (k - d < 0) continue;
            for (int32_t p : hist[(k - d) % m.d1]) deliver(p, d, tnow);
        }
    }
    add_input(active, ie.data());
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

// "spinnaker" (float64 model of sPyNNaker IF_curr_exp; FACTS section 7): c = [exp_TC, R, init_e,
// init_i, decay_e, decay_i]; tref in ticks:
//   per neuron: isyn += ring[k] * init; if timer <= 0: I = ie + ii + i_offset + noise,
//   alpha = I R + v_rest, v = alpha - exp_TC (alpha - v) else timer -= 1; spike if v >= v_thresh
//   (v = v_reset_i, timer = T_refract); isyn *= decay.
//   Spikes of tick k land in ring slot k + d (d >= 1); this step's input lands at k + 1 (a source
//   spike sent at tick k with delay 1). A dead neuron is not updated at all.
void Trial::step_spinnaker(const int64_t *active, const double *nz) {
    const Model &m = *M;
    const int64_t np_ = padded(m.n);
    LoopArgs a = loop_args(nz);
    a.rbe = rbe.data() + (size_t)(k % R) * np_;
    a.rbi = rbi.data() + (size_t)(k % R) * np_;
    if (isa_level() == 1)
        spinnaker_avx2(a);
    else
        spinnaker_sse2(a);
    collect_spikes();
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
    // |grid[i] - value| is non-increasing left of the first grid >= value and non-decreasing from it
    const int64_t p = std::lower_bound(grid, grid + M, value) - grid;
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

// the J = 4 readout over AVX2 registers holding the 4 outputs of one lane: the same products and
// sums per (output, lane) as the scalar loop, hence the same bits
__attribute__((target("avx2"))) static void dot4_avx2(const double *fm, const int64_t *fl, const double *E, int64_t k,
                                                      const double *C, int64_t n, int64_t off, double *acc) {
    vd4 A[4];
    for (int lane = 0; lane < 4; ++lane)
        for (int j = 0; j < 4; ++j) A[lane][j] = acc[4 * j + lane];
    for (int64_t i = 0; i < n; ++i) {
        const int64_t last = fl[i];
        if (last < 0) continue;
        const double r = fm[i] * E[k - last];
        const int64_t gi = off + i;
        vd4 c;
        __builtin_memcpy(&c, C + (size_t)gi * 4, sizeof c);
        A[gi & 3] += r * c;
    }
    for (int lane = 0; lane < 4; ++lane)
        for (int j = 0; j < 4; ++j) acc[4 * j + lane] = A[lane][j];
}

void run_closed_loop(const ClosedLoop &cl, std::vector<Trial> &trials, double *command, double *outputs,
                     const std::vector<uint8_t *> &spikes) {
    const int L = cl.L, J = cl.J;
    const bool mono = cl.mode == MONOLITHIC;
    const int n_out = mono ? 1 : L;
    std::vector<double> cmd(cl.start), out((size_t)L * J, 0.0), fb((size_t)L * J);
    std::vector<int64_t> active((size_t)L * J);
    std::vector<double> acc((size_t)J * 4);
    for (int j = 0; j < J; ++j) command[j] = cl.start[j];
    for (int l = 0; l < L; ++l)
        for (int j = 0; j < J; ++j) fb[(size_t)l * J + j] = cl.start[j];
    int n_alive = 0;
    for (int l = 0; l < L; ++l) n_alive += cl.alive[l] ? 1 : 0;
    for (int64_t k = 0; k < cl.steps; ++k) {
        if (mono) std::fill(acc.begin(), acc.end(), 0.0);
        int64_t gbase = 0;  // monolithic: global neuron offset of liquid l
        for (int l = 0; l < L; ++l) {
            Trial &T = trials[l];
            const int64_t n = T.M->n;
            const double *f = fb.data() + (size_t)l * J;
            int64_t *act = active.data() + (size_t)l * J;
            for (int j = 0; j < J; ++j)
                act[j] = j * cl.M + encode_index(cl.grid.data() + (size_t)j * cl.M, cl.M, cl.grid_sorted,
                                                 (f[j] - cl.bias[j]) / cl.range[j]);
            for (int j = 0; j < J; ++j)
                if (act[j] < j * cl.M) act[j] = -1;
            T.step(act);
            if (spikes[l]) {
                uint8_t *row = spikes[l] + (size_t)k * n;
                for (int32_t i : T.spikes) row[i] = 1;
            }
            // filter read at t = k dt fused with the readout dot product (4 interleaved partial sums
            // per output: lane i % 4, lanes combined as (a0 + a1) + (a2 + a3))
            if (!mono) std::fill(acc.begin(), acc.end(), 0.0);
            if (mono && !cl.alive[l]) {  // a disconnected column's block of the state is zero
                gbase += n;
                continue;
            }
            const double *C = cl.coefT[mono ? 0 : l].data();
            const int64_t off = mono ? gbase : 0;
            const double *E = T.M->ftab.data();
            if (J == 4 && isa_level() == 1) {
                dot4_avx2(T.fm.data(), T.fl.data(), E, k, C, n, off, acc.data());
            } else {
                for (int64_t i = 0; i < n; ++i) {
                    const int64_t last = T.fl[i];
                    if (last < 0) continue;  // reads 0: adds exact zeros
                    const double r = T.fm[i] * E[k - last];
                    const int64_t gi = off + i;
                    const double *ci = C + (size_t)gi * J;
                    double *a = acc.data() + (gi & 3);
                    for (int j = 0; j < J; ++j) a[4 * j] += r * ci[j];
                }
            }
            if (!mono) {
                double *o = out.data() + (size_t)l * J;
                for (int j = 0; j < J; ++j) {
                    const double *a = acc.data() + 4 * j;
                    const double dot = (a[0] + a[1]) + (a[2] + a[3]);
                    o[j] = cl.bias[j] + (dot + cl.intercept[(size_t)l * J + j]) * cl.range[j];
                }
            }
            gbase += n;
        }
        if (mono) {
            for (int j = 0; j < J; ++j) {
                const double *a = acc.data() + 4 * j;
                const double dot = (a[0] + a[1]) + (a[2] + a[3]);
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

// ------------------------------------------------------------------------------------------------

void parallel_for(int64_t n, int threads, const std::function<void(int64_t)> &fn) {
    if (threads <= 1 || n <= 1) {
        for (int64_t i = 0; i < n; ++i) fn(i);
        return;
    }
    const int nt = (int)std::min<int64_t>(threads, n);
    std::atomic<int64_t> next{0};
    std::exception_ptr err;
    std::mutex mu;
    std::vector<std::thread> pool;
    pool.reserve(nt);
    for (int t = 0; t < nt; ++t) {
        pool.emplace_back([&]() {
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
        });
    }
    for (auto &th : pool) th.join();
    if (err) std::rethrow_exception(err);
}

}  // namespace lsm
