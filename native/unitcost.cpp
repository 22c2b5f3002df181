// Unit costs for the bench's physical-limit rows (lsmarm.bench): what one neuron update and one synaptic
// delivery cost this machine in a tight loop, timed in the same binary and the same run as the trials.
//   unit_update:  `steps` passes of a branch-free forward-Euler LIF update over n neurons (the arrays a bee
//                 step reads: v, hold count, ie, ii, i_offset, noise, v_reset; writes v, hold count, ie, ii),
//                 in AVX2 where the CPU has it, else scalar.
//   unit_deliver: the scattered adds acc[post[j]] += weight[j] of every synapse of every listed spike, in
//                 order (a compressed out-list per neuron, as the kernel delivers).
//   unit_stp:     the same delivery through Tsodyks-Markram synapses (thesis section 2.3.7): per synapse the
//                 decays of u and x since its last update looked up in a per-synapse table (the kernel's
//                 table of 4 steps; a gap outside 1..4 steps is clamped into it, so no exp is ever called),
//                 u and x updated, acc[post] += weight u x, the state written back.
// All return (seconds, result array): the result lets a test check the work against numpy bit for bit.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "lsm.hpp"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

// the hold (refractory) count is kept as a double here (one vector type for the whole pass); the scalar loop
// is the baseline and the AVX2 loop's tail, with the same operations in the same order (no FMA)
template <int Tag>
void update_pass(int64_t n, double *v, double *t, double *ie, double *ii, const double *io, const double *nz,
                 const double *vr, double leak, double gain, double thresh, double hold, double de, double di) {
    for (int64_t i = 0; i < n; ++i) {
        const double ti = t[i];
        const double nv = v[i] + (io[i] + ie[i] + ii[i] + nz[i] - v[i] * leak) * gain;
        const bool held = ti > 0.0;
        const bool spike = (nv >= thresh) & !held;
        v[i] = (held | spike) ? vr[i] : nv;
        t[i] = spike ? hold : std::max(ti - 1.0, 0.0);
        ie[i] *= de;
        ii[i] *= di;
    }
}

__attribute__((target("avx2"))) void update_pass_avx2(int64_t n, double *v, double *t, double *ie, double *ii,
                                                     const double *io, const double *nz, const double *vr, double leak,
                                                     double gain, double thresh, double hold, double de, double di) {
    const __m256d L = _mm256_set1_pd(leak), G = _mm256_set1_pd(gain), TH = _mm256_set1_pd(thresh),
                  H = _mm256_set1_pd(hold), DE = _mm256_set1_pd(de), DI = _mm256_set1_pd(di),
                  one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
    int64_t i = 0;
    for (; i + 4 <= n; i += 4) {
        const __m256d vi = _mm256_loadu_pd(v + i), ti = _mm256_loadu_pd(t + i), e = _mm256_loadu_pd(ie + i),
                      in = _mm256_loadu_pd(ii + i);
        const __m256d sum = _mm256_add_pd(_mm256_add_pd(_mm256_add_pd(_mm256_loadu_pd(io + i), e), in), _mm256_loadu_pd(nz + i));
        const __m256d nv = _mm256_add_pd(vi, _mm256_mul_pd(_mm256_sub_pd(sum, _mm256_mul_pd(vi, L)), G));
        const __m256d held = _mm256_cmp_pd(ti, zero, _CMP_GT_OQ);
        const __m256d spike = _mm256_andnot_pd(held, _mm256_cmp_pd(nv, TH, _CMP_GE_OQ));
        _mm256_storeu_pd(v + i, _mm256_blendv_pd(nv, _mm256_loadu_pd(vr + i), _mm256_or_pd(held, spike)));
        _mm256_storeu_pd(t + i, _mm256_blendv_pd(_mm256_max_pd(_mm256_sub_pd(ti, one), zero), H, spike));
        _mm256_storeu_pd(ie + i, _mm256_mul_pd(e, DE));
        _mm256_storeu_pd(ii + i, _mm256_mul_pd(in, DI));
    }
    update_pass<1>(n - i, v + i, t + i, ie + i, ii + i, io + i, nz + i, vr + i, leak, gain, thresh, hold, de, di);
}

void update_pass_base(int64_t n, double *v, double *t, double *ie, double *ii, const double *io, const double *nz,
                      const double *vr, double leak, double gain, double thresh, double hold, double de, double di) {
    update_pass<0>(n, v, t, ie, ii, io, nz, vr, leak, gain, thresh, hold, de, di);
}

using Clock = std::chrono::steady_clock;
using F64 = py::array_t<double, py::array::c_style | py::array::forcecast>;
using I64 = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;

void need(bool ok, const std::string &msg) {
    if (!ok) throw py::value_error(msg);
}

}  // namespace

void register_unitcost(py::module_ &m) {
    m.def(
        "unit_update",
        [](F64 v0, F64 io, F64 noise, F64 vr, int64_t steps, double leak, double gain, double thresh, int hold,
           double de, double di) {
            const int64_t n = v0.size();
            need(v0.ndim() == 1 && n >= 1 && io.size() == n && vr.size() == n, "v0, io and vr must be (n,) arrays, n >= 1");
            need(noise.ndim() == 2 && noise.shape(1) == n && noise.shape(0) >= 1, "noise must be (rows, n), rows >= 1");
            need(steps >= 1 && steps <= (int64_t)1 << 32, "steps must be in [1, 2**32]");
            need(hold >= 0 && hold <= 65535, "hold must be in [0, 65535] steps");
            std::vector<double> v(v0.data(), v0.data() + n), ie(n, 0.5), ii(n, -0.5);
            std::vector<double> t(n, 0.0);
            const int64_t rows = noise.shape(0);
            const double *pio = io.data(), *pnz = noise.data(), *pvr = vr.data();
            const bool avx2 = __builtin_cpu_supports("avx2");
            double seconds;
            {
                py::gil_scoped_release rel;
                const auto t0 = Clock::now();
                for (int64_t k = 0; k < steps; ++k) {
                    const double *nz = pnz + (k % rows) * n;
                    if (avx2)
                        update_pass_avx2(n, v.data(), t.data(), ie.data(), ii.data(), pio, nz, pvr, leak, gain, thresh,
                                         (double)hold, de, di);
                    else
                        update_pass_base(n, v.data(), t.data(), ie.data(), ii.data(), pio, nz, pvr, leak, gain, thresh,
                                         (double)hold, de, di);
                }
                seconds = std::chrono::duration<double>(Clock::now() - t0).count();
            }
            py::array_t<double> out({(py::ssize_t)4, (py::ssize_t)n});
            double *o = out.mutable_data();
            for (int64_t i = 0; i < n; ++i) {
                o[i] = v[i];
                o[n + i] = t[i];
                o[2 * n + i] = ie[i];
                o[3 * n + i] = ii[i];
            }
            return py::make_tuple(seconds, out);
        },
        py::arg("v0"), py::arg("io"), py::arg("noise"), py::arg("vr"), py::arg("steps"), py::arg("leak"),
        py::arg("gain"), py::arg("thresh"), py::arg("hold"), py::arg("de"), py::arg("di"),
        "Bench unit cost: `steps` branch-free LIF update passes over n neurons (noise row k % rows at step k); returns "
        "(seconds, (4, n) final v, hold count, ie, ii).");

    m.def(
        "unit_deliver",
        [](I64 start, I64 post, F64 weight, I64 spikes, int64_t n, int64_t reps) {
            const int64_t pre_n = start.size() - 1;
            need(start.ndim() == 1 && pre_n >= 1, "start must be a (neurons + 1,) array");
            need(post.size() == weight.size(), "post and weight must have the same length");
            need(n >= 1, "n must be >= 1");
            need(reps >= 1 && reps <= (int64_t)1 << 20, "reps must be in [1, 2**20]");
            const int64_t *ps = start.data(), *pp = post.data(), *sp = spikes.data();
            const double *pw = weight.data();
            need(ps[0] == 0 && ps[pre_n] == (int64_t)post.size(), "start must run from 0 to len(post)");
            for (int64_t i = 0; i < pre_n; ++i) need(ps[i] <= ps[i + 1], "start must not decrease");
            for (py::ssize_t j = 0; j < post.size(); ++j) need(pp[j] >= 0 && pp[j] < n, "post must be in [0, n)");
            for (py::ssize_t s = 0; s < spikes.size(); ++s) need(sp[s] >= 0 && sp[s] < pre_n, "spikes must be in [0, neurons)");
            const int64_t S = spikes.size();
            std::vector<double> acc(n, 0.0);
            double seconds;
            {
                py::gil_scoped_release rel;
                const auto t0 = Clock::now();
                for (int64_t r = 0; r < reps; ++r)
                    for (int64_t s = 0; s < S; ++s)
                        for (int64_t j = ps[sp[s]], e = ps[sp[s] + 1]; j < e; ++j) acc[pp[j]] += pw[j];
                seconds = std::chrono::duration<double>(Clock::now() - t0).count();
            }
            return py::make_tuple(seconds, py::array_t<double>((py::ssize_t)n, acc.data()));
        },
        py::arg("start"), py::arg("post"), py::arg("weight"), py::arg("spikes"), py::arg("n"), py::arg("reps") = 1,
        "Bench unit cost: `reps` times, acc[post[j]] += weight[j] for j in start[i]..start[i+1] of every i in "
        "`spikes`, in order; returns (seconds, (n,) acc).");

    m.def(
        "unit_stp",
        [](I64 start, I64 post, F64 weight, F64 U, F64 D, F64 F, I64 spikes, I64 steps, double dt, int64_t n,
           int64_t reps) {
            const int64_t pre_n = start.size() - 1, S = post.size();
            need(start.ndim() == 1 && pre_n >= 1, "start must be a (neurons + 1,) array");
            need(weight.size() == S && U.size() == S && D.size() == S && F.size() == S,
                 "post, weight, U, D and F must have the same length");
            need(spikes.size() == steps.size(), "spikes and steps must have the same length");
            need(n >= 1, "n must be >= 1");
            need(dt > 0, "dt must be > 0");
            need(reps >= 1 && reps <= (int64_t)1 << 20, "reps must be in [1, 2**20]");
            const int64_t *ps = start.data(), *pp = post.data(), *sp = spikes.data(), *sk = steps.data();
            const double *pw = weight.data(), *pU = U.data(), *pD = D.data(), *pF = F.data();
            need(ps[0] == 0 && ps[pre_n] == S, "start must run from 0 to len(post)");
            for (int64_t i = 0; i < pre_n; ++i) need(ps[i] <= ps[i + 1], "start must not decrease");
            for (int64_t j = 0; j < S; ++j) {
                need(pp[j] >= 0 && pp[j] < n, "post must be in [0, n)");
                need(pD[j] > 0 && pF[j] > 0, "D and F must be > 0");
            }
            for (py::ssize_t s = 0; s < spikes.size(); ++s) need(sp[s] >= 0 && sp[s] < pre_n, "spikes must be in [0, neurons)");
            const int64_t T = lsm::Model::STP_TABLE, nsp = spikes.size();
            std::vector<double> tab((size_t)S * 2 * T);
            for (int64_t j = 0; j < S; ++j)
                for (int64_t q = 1; q <= T; ++q) {
                    tab[(size_t)j * 2 * T + q - 1] = std::exp(-(double)q * dt / pF[j]);
                    tab[(size_t)j * 2 * T + T + q - 1] = std::exp(-(double)q * dt / pD[j]);
                }
            // the kernel's record of a synapse's state (u, x, last step, U)
            std::vector<lsm::StpState> st((size_t)S);
            for (int64_t j = 0; j < S; ++j) st[(size_t)j] = lsm::StpState{pU[j], 1.0, -T, pU[j]};
            // the updates as one flat list (synapse, step), made before the clock starts: the timed loop is the
            // update alone
            std::vector<int64_t> js, ks;
            for (int64_t s = 0; s < nsp; ++s)
                for (int64_t j = ps[sp[s]]; j < ps[sp[s] + 1]; ++j) {
                    js.push_back(j);
                    ks.push_back(sk[s]);
                }
            const int64_t C = (int64_t)js.size();
            const int64_t *pj = js.data(), *pk = ks.data();
            std::vector<double> acc(n, 0.0);
            double seconds;
            {
                py::gil_scoped_release rel;
                const auto t0 = Clock::now();
                for (int64_t r = 0; r < reps; ++r)
                    for (int64_t q = 0; q < C; ++q) {
                        const int64_t j = pj[q], k = pk[q];
                        lsm::StpState &z = st[(size_t)j];
                        const int64_t g = std::min(std::max(k - z.kl, (int64_t)1), T);
                        const double eF = tab[(size_t)j * 2 * T + g - 1], eD = tab[(size_t)j * 2 * T + T + g - 1];
                        const double Uu = z.U;
                        double u = Uu + (z.u - Uu) * eF;
                        double x = 1.0 + (z.x - 1.0) * eD;
                        acc[pp[j]] += pw[j] * u * x;
                        x = x * (1.0 - u);
                        u = u + Uu * (1.0 - u);
                        z.u = u;
                        z.x = x;
                        z.kl = k;
                    }
                seconds = std::chrono::duration<double>(Clock::now() - t0).count();
            }
            return py::make_tuple(seconds, py::array_t<double>((py::ssize_t)n, acc.data()));
        },
        py::arg("start"), py::arg("post"), py::arg("weight"), py::arg("U"), py::arg("D"), py::arg("F"), py::arg("spikes"),
        py::arg("steps"), py::arg("dt"), py::arg("n"), py::arg("reps") = 1,
        "Bench unit cost: `reps` times, every synapse j in start[i]..start[i+1] of every spike i (at step steps[s]) "
        "through its Tsodyks-Markram state (u, x decayed by exp(-g dt / F), exp(-g dt / D), g the steps since its "
        "last update clamped to [1, 4]; acc[post[j]] += weight[j] u x; then x *= 1 - u, u += U (1 - u)), in order; "
        "returns (seconds, (n,) acc).");
}
