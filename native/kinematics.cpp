// The forward kinematics' per-pose product r @ Rz(q) (lsmarm.robots.baxter._chain) for a whole trajectory.
// Rz(q) = [[c, -s, 0], [s, c, 0], [0, 0, 1]] with c = cos q, s = sin q as numpy gives them. The entries are
// formed as OpenBLAS's dgemm forms a 3 x 3 product (what numpy's stacked matmul called, one BLAS call per
// pose): out[i][j] = fma(r[i][2], b[2][j], fma(r[i][1], b[1][j], r[i][0] * b[0][j])), zero and one terms
// included (so signed zeros come out alike); std::fma is the exactly rounded fused multiply-add on every
// CPU. Tested bit for bit against numpy's r @ Rz(q) (tests/test_robots.py).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace py = pybind11;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// inlined into both instances below (the generic one, and one with the FMA instructions inlined): the same values
static inline __attribute__((always_inline)) void rz_body(const double *r, const double *c, const double *s,
                                                        py::ssize_t n, double *out) {
    for (py::ssize_t k = 0; k < n; ++k) {
        const double *a = r + 9 * k;
        double *o = out + 9 * k;
        const double b[3][3] = {{c[k], -s[k], 0.0}, {s[k], c[k], 0.0}, {0.0, 0.0, 1.0}};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                o[3 * i + j] = std::fma(a[3 * i + 2], b[2][j], std::fma(a[3 * i + 1], b[1][j], a[3 * i] * b[0][j]));
    }
}

__attribute__((target("fma"))) static void rz_fma(const double *r, const double *c, const double *s, py::ssize_t n,
                                                 double *out) {
    rz_body(r, c, s, n, out);
}
static void rz_generic(const double *r, const double *c, const double *s, py::ssize_t n, double *out) {
    rz_body(r, c, s, n, out);
}

void rz_product(const double *r, const double *c, const double *s, py::ssize_t n, double *out) {
    static const bool fma = __builtin_cpu_supports("fma");
    (fma ? rz_fma : rz_generic)(r, c, s, n, out);
}

}  // namespace

void register_kinematics(py::module_ &m) {
    m.def(
        "rz_product",
        [](Array r, Array c, Array s) {
            if (r.ndim() != 3 || r.shape(1) != 3 || r.shape(2) != 3)
                throw py::value_error("r must be shaped (n, 3, 3)");
            const py::ssize_t n = r.shape(0);
            if (c.ndim() != 1 || s.ndim() != 1 || c.shape(0) != n || s.shape(0) != n)
                throw py::value_error("c and s must be shaped (" + std::to_string(n) + ",), as r's first axis");
            Array out({n, py::ssize_t(3), py::ssize_t(3)});
            const double *pr = r.data(), *pc = c.data(), *ps = s.data();
            double *po = out.mutable_data();
            {
                py::gil_scoped_release release;
                rz_product(pr, pc, ps, n, po);
            }
            return out;
        },
        py::arg("r"), py::arg("c"), py::arg("s"),
        "r @ [[c, -s, 0], [s, c, 0], [0, 0, 1]] per pose (n, 3, 3), the entries as a 3 x 3 dgemm's fused "
        "multiply-add chain.");
}
