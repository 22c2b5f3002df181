// Python-facing helpers of the kernel's bindings: the closed loop's host arithmetic from Python arguments, shared by the kernel's own closed loop
// (lsm_closed_loop, lsm_py.cpp) and the SpiNNaker emulator's (spin_closed_loop, spinnaker_core.cpp).
#pragma once

#include <pybind11/numpy.h>

#include <string>
#include <vector>

#include "lsm.hpp"

namespace lsm {

// an array's shape as Python writes it, for error messages: (3,), (2, 4)
inline std::string shape_str(const pybind11::array &a) {
    std::string s = "(";
    for (pybind11::ssize_t d = 0; d < a.ndim(); ++d)
        s += std::to_string(a.shape(d)) + (a.ndim() == 1 || d + 1 < a.ndim() ? "," : "");
    return s + ")";
}

// one liquid as the loop sees it: neurons, code groups, input sources
struct LoopShape {
    int64_t n, G, n_inputs;
};

// every argument checked (ValueError naming it): mode code, grid (J, M), the readouts' coefs (J, n_r) and
// intercepts (R, J), bias, range, start (J,), steps, column_alive (L,), against the liquids' shapes
ClosedLoop closed_loop_of(int mode, const pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast> &grid,
                          const std::vector<pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast>> &coefs,
                          const pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast> &intercepts,
                          const pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast> &bias,
                          const pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast> &range,
                          const pybind11::array_t<double, pybind11::array::c_style | pybind11::array::forcecast> &start,
                          int64_t steps,
                          const pybind11::array_t<bool, pybind11::array::c_style | pybind11::array::forcecast> &alive,
                          const std::vector<LoopShape> &liquids);

}  // namespace lsm
