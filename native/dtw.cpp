// Dynamic time warping with Euclidean local cost (the author's DTW repository, dtw_python/src/dtw_python.c):
//   A[i,j] = d(a_i, b_j) + min(A[i-1,j-1], A[i-1,j], A[i,j-1]),  cost = A[n-1, m-1].
// Rolling rows, O(n m) time, O(m) memory; the GIL is released for the loop.
#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// One block of local costs: c[j - j0] = sqrt(sum over k of (ai[k] - b[j][k])^2) for j in [j0, j1), the squares
// summed in dimension order (starting from the first square: 0 + x = x for the x >= +0 of a square), lane-
// parallel over j with AVX2 (vsqrtpd is the IEEE square root, as sqrtsd); bt is b transposed (d rows of m).
static inline __attribute__((always_inline)) void costs_tail(const double *ai, const double *bt, py::ssize_t m,
                                                             py::ssize_t d, py::ssize_t j0, py::ssize_t j,
                                                             py::ssize_t j1, double *__restrict c) {
    for (; j < j1; ++j) {
        double t = ai[0] - bt[j];
        double acc = t * t;
        for (py::ssize_t k = 1; k < d; ++k) {
            t = ai[k] - bt[k * m + j];
            acc += t * t;
        }
        c[j - j0] = std::sqrt(acc);
    }
}

__attribute__((target("avx2"))) static void block_costs_avx2(const double *ai, const double *bt, py::ssize_t m,
                                                             py::ssize_t d, py::ssize_t j0, py::ssize_t j1,
                                                             double *__restrict c) {
    py::ssize_t j = j0;
    for (; j + 4 <= j1; j += 4) {
        __m256d t = _mm256_sub_pd(_mm256_set1_pd(ai[0]), _mm256_loadu_pd(bt + j));
        __m256d acc = _mm256_mul_pd(t, t);
        for (py::ssize_t k = 1; k < d; ++k) {
            t = _mm256_sub_pd(_mm256_set1_pd(ai[k]), _mm256_loadu_pd(bt + k * m + j));
            acc = _mm256_add_pd(acc, _mm256_mul_pd(t, t));
        }
        _mm256_storeu_pd(c + (j - j0), _mm256_sqrt_pd(acc));
    }
    costs_tail(ai, bt, m, d, j0, j, j1, c);
}

static void block_costs_generic(const double *ai, const double *bt, py::ssize_t m, py::ssize_t d, py::ssize_t j0,
                                py::ssize_t j1, double *__restrict c) {
    costs_tail(ai, bt, m, d, j0, j0, j1, c);
}

template <bool AVX2>
static inline __attribute__((always_inline)) void block_costs(const double *ai, const double *bt, py::ssize_t m,
                                                              py::ssize_t d, py::ssize_t j0, py::ssize_t j1,
                                                              double *__restrict c) {
    if constexpr (AVX2)
        block_costs_avx2(ai, bt, m, d, j0, j1, c);
    else
        block_costs_generic(ai, bt, m, d, j0, j1, c);
}

// A[i,j] = cost + min(A[i,j-1], min(A[i-1,j], A[i-1,j-1])): one min and one add on the chain through the row
// (the min of three is the same value in any order: no NaN arises from finite inputs, and no -0, every cost
// being >= +0; so these are A[i,j] bit for bit). Four rows run interleaved, each one column behind nothing:
// row r's cell j needs row r - 1's cells j and j - 1, both just made (kept in registers), so the four chains
// overlap; only the fourth row is stored (the next group's row above). The costs are made in blocks of
// columns just before the chains use them, so their square roots overlap the chains of the block before.
template <bool AVX2>
static inline __attribute__((always_inline)) double dtw_body(const double *a, py::ssize_t n, const double *b,
                                                             py::ssize_t m, py::ssize_t d) {
    constexpr py::ssize_t BLOCK = 256;
    std::vector<double> bt((size_t)(d * m)), prev(m), next(m), cb(4 * BLOCK);
    for (py::ssize_t j = 0; j < m; ++j)
        for (py::ssize_t k = 0; k < d; ++k) bt[(size_t)(k * m + j)] = b[j * d + k];
    double *k0 = cb.data(), *k1 = k0 + BLOCK, *k2 = k1 + BLOCK, *k3 = k2 + BLOCK;
    // row 0: A[0,0] = cost (+ 0, which changes no cost >= +0), A[0,j] = cost + A[0,j-1]
    for (py::ssize_t j0 = 0; j0 < m; j0 += BLOCK) {
        const py::ssize_t j1 = std::min(m, j0 + BLOCK);
        block_costs<AVX2>(a, bt.data(), m, d, j0, j1, k0);
        for (py::ssize_t j = j0; j < j1; ++j) prev[j] = j == 0 ? k0[0] : k0[j - j0] + prev[j - 1];
    }
    py::ssize_t i = 1;
    for (; i + 3 < n; i += 4) {  // rows i .. i + 3 from prev = row i - 1
        const double *p = prev.data();
        double *__restrict w = next.data();
        double l0 = 0, l1 = 0, l2 = 0, l3 = 0;  // each row's cell j - 1
        for (py::ssize_t j0 = 0; j0 < m; j0 += BLOCK) {
            const py::ssize_t j1 = std::min(m, j0 + BLOCK);
            block_costs<AVX2>(a + i * d, bt.data(), m, d, j0, j1, k0);
            block_costs<AVX2>(a + (i + 1) * d, bt.data(), m, d, j0, j1, k1);
            block_costs<AVX2>(a + (i + 2) * d, bt.data(), m, d, j0, j1, k2);
            block_costs<AVX2>(a + (i + 3) * d, bt.data(), m, d, j0, j1, k3);
            py::ssize_t j = j0;
            if (j == 0) {  // column 0: only the cell above
                l0 = k0[0] + p[0];
                l1 = k1[0] + l0;
                l2 = k2[0] + l1;
                l3 = k3[0] + l2;
                w[0] = l3;
                j = 1;
            }
            for (; j < j1; ++j) {
                const py::ssize_t q = j - j0;
                const double u0 = k0[q] + std::min(l0, std::min(p[j], p[j - 1]));
                const double u1 = k1[q] + std::min(l1, std::min(u0, l0));
                const double u2 = k2[q] + std::min(l2, std::min(u1, l1));
                const double u3 = k3[q] + std::min(l3, std::min(u2, l2));
                l0 = u0;
                l1 = u1;
                l2 = u2;
                l3 = u3;
                w[j] = u3;
            }
        }
        std::swap(prev, next);
    }
    for (; i < n; ++i) {  // the last rows, one at a time
        const double *p = prev.data();
        double *__restrict w = next.data();
        double l = 0;
        for (py::ssize_t j0 = 0; j0 < m; j0 += BLOCK) {
            const py::ssize_t j1 = std::min(m, j0 + BLOCK);
            block_costs<AVX2>(a + i * d, bt.data(), m, d, j0, j1, k0);
            for (py::ssize_t j = j0; j < j1; ++j) {
                l = j == 0 ? k0[0] + p[0] : k0[j - j0] + std::min(l, std::min(p[j], p[j - 1]));
                w[j] = l;
            }
        }
        std::swap(prev, next);
    }
    return prev[m - 1];
}

__attribute__((target("avx2"))) static double dtw_avx2(const double *a, py::ssize_t n, const double *b, py::ssize_t m,
                                                       py::ssize_t d) {
    return dtw_body<true>(a, n, b, m, d);
}
static double dtw_generic(const double *a, py::ssize_t n, const double *b, py::ssize_t m, py::ssize_t d) {
    return dtw_body<false>(a, n, b, m, d);
}

double dtw_raw(const double *a, py::ssize_t n, const double *b, py::ssize_t m, py::ssize_t d) {
    static const bool avx2 = __builtin_cpu_supports("avx2");
    return avx2 ? dtw_avx2(a, n, b, m, d) : dtw_generic(a, n, b, m, d);
}

Array as_2d(const py::handle &obj, const char *name) {
    Array arr = Array::ensure(obj);
    if (!arr) throw py::type_error(std::string(name) + " must be convertible to a float64 array");
    if (arr.ndim() == 1) arr = arr.reshape({arr.shape(0), py::ssize_t(1)});
    if (arr.ndim() != 2)
        throw py::value_error(std::string(name) + " must be shaped (n, d), got ndim=" + std::to_string(arr.ndim()));
    if (arr.shape(0) < 1) throw py::value_error(std::string(name) + " must have at least one row");
    const double *p = arr.data();
    for (py::ssize_t i = 0; i < arr.size(); ++i)
        if (!std::isfinite(p[i])) throw py::value_error(std::string(name) + " contains NaN or infinity");
    return arr;
}

}  // namespace

void register_dtw(py::module_ &m) {
    m.def(
        "dtw",
        [](py::object a_obj, py::object b_obj) {
            Array a = as_2d(a_obj, "a");
            Array b = as_2d(b_obj, "b");
            if (a.shape(1) != b.shape(1))
                throw py::value_error("a and b must have the same number of columns, got " +
                                      std::to_string(a.shape(1)) + " and " + std::to_string(b.shape(1)));
            const double *pa = a.data();
            const double *pb = b.data();
            const py::ssize_t n = a.shape(0), mm = b.shape(0), d = a.shape(1);
            double r;
            {
                py::gil_scoped_release release;
                r = dtw_raw(pa, n, pb, mm, d);
            }
            return r;
        },
        py::arg("a"), py::arg("b"),
        "Unnormalised DTW cost (sum of Euclidean distances along the optimal path) of two (n, d) arrays.");
}
