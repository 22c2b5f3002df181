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

// c[j] = sqrt(c[j]), 4 lanes at a time (vsqrtpd is the IEEE square root, as sqrtsd)
__attribute__((target("avx2"))) static void sqrt_avx2(double *c, py::ssize_t m) {
    py::ssize_t j = 0;
    for (; j + 4 <= m; j += 4) _mm256_storeu_pd(c + j, _mm256_sqrt_pd(_mm256_loadu_pd(c + j)));
    for (; j < m; ++j) c[j] = std::sqrt(c[j]);
}

// Row by row: the row's local costs first (sqrt of the sum of squares in dimension order, lane-parallel over
// j: b is transposed once), then the serial recurrence cur[j] = cost[j] + min(cur[j - 1], min(prev[j],
// prev[j - 1])), one min and one add on the chain through cur (the min of three is the same value in any
// order: no NaN arises from finite inputs, and no -0, every cost being >= +0; so these are A[i,j] bit for
// bit). Two rows run interleaved, row i + 1 right behind row i: two such chains at once.
template <bool AVX2>
static inline __attribute__((always_inline)) double dtw_body(const double *a, py::ssize_t n, const double *b,
                                                             py::ssize_t m, py::ssize_t d) {
    std::vector<double> bt((size_t)(d * m)), c0(m), c1(m), prev(m), r0(m), r1(m);
    for (py::ssize_t j = 0; j < m; ++j)
        for (py::ssize_t k = 0; k < d; ++k) bt[(size_t)(k * m + j)] = b[j * d + k];
    const auto costs = [&](const double *ai, double *__restrict c) {
        for (py::ssize_t j = 0; j < m; ++j) c[j] = 0.0;
        for (py::ssize_t k = 0; k < d; ++k) {
            const double x = ai[k];
            const double *__restrict bk = bt.data() + k * m;
            for (py::ssize_t j = 0; j < m; ++j) {
                const double diff = x - bk[j];
                c[j] += diff * diff;
            }
        }
        if (AVX2)
            sqrt_avx2(c, m);
        else
            for (py::ssize_t j = 0; j < m; ++j) c[j] = std::sqrt(c[j]);
    };
    // row 0: A[0,0] = cost (+ 0, which changes no cost >= +0), A[0,j] = cost + A[0,j-1]
    costs(a, c0.data());
    prev[0] = c0[0];
    for (py::ssize_t j = 1; j < m; ++j) prev[j] = c0[j] + prev[j - 1];
    py::ssize_t i = 1;
    for (; i + 1 < n; i += 2) {  // rows i and i + 1 from prev = row i - 1
        costs(a + i * d, c0.data());
        costs(a + (i + 1) * d, c1.data());
        double *__restrict p = prev.data(), *__restrict u = r0.data(), *__restrict w = r1.data();
        const double *__restrict k0 = c0.data(), *__restrict k1 = c1.data();
        u[0] = k0[0] + p[0];
        w[0] = k1[0] + u[0];
        for (py::ssize_t j = 1; j < m; ++j) {
            u[j] = k0[j] + std::min(u[j - 1], std::min(p[j], p[j - 1]));
            w[j] = k1[j] + std::min(w[j - 1], std::min(u[j], u[j - 1]));
        }
        std::swap(prev, r1);
    }
    for (; i < n; ++i) {
        costs(a + i * d, c0.data());
        double *__restrict p = prev.data(), *__restrict u = r0.data();
        u[0] = c0[0] + p[0];
        for (py::ssize_t j = 1; j < m; ++j) u[j] = c0[j] + std::min(u[j - 1], std::min(p[j], p[j - 1]));
        std::swap(prev, r0);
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
