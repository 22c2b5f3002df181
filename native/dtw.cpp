// Dynamic time warping with Euclidean local cost (the author's DTW repository, dtw_python/src/dtw_python.c):
//   A[i,j] = d(a_i, b_j) + min(A[i-1,j-1], A[i-1,j], A[i,j-1]),  cost = A[n-1, m-1].
// Two rolling rows, O(n m) time, O(m) memory; the GIL is released for the loop.
#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

double dtw_raw(const double *a, py::ssize_t n, const double *b, py::ssize_t m, py::ssize_t d) {
    const double inf = std::numeric_limits<double>::infinity();
    std::vector<double> prev(m, inf), cur(m, inf);
    for (py::ssize_t i = 0; i < n; ++i) {
        const double *ai = a + i * d;
        for (py::ssize_t j = 0; j < m; ++j) {
            const double *bj = b + j * d;
            double s = 0.0;
            for (py::ssize_t k = 0; k < d; ++k) {
                const double diff = ai[k] - bj[k];
                s += diff * diff;
            }
            const double cost = std::sqrt(s);
            double best;
            if (i == 0 && j == 0) {
                best = 0.0;
            } else {
                best = inf;
                if (i > 0) best = prev[j];
                if (j > 0) best = std::min(best, cur[j - 1]);
                if (i > 0 && j > 0) best = std::min(best, prev[j - 1]);
            }
            cur[j] = cost + best;
        }
        std::swap(prev, cur);
    }
    return prev[m - 1];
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
