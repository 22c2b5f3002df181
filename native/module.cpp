// The lsmarm._kernel extension module: one PYBIND11_MODULE, each source file registers its part.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void register_dtw(py::module_ &m);
void register_spinnaker(py::module_ &m);
void register_lsm(py::module_ &m);
void register_kinematics(py::module_ &m);

PYBIND11_MODULE(_kernel, m) {
    m.doc() = "lsmarm native kernel: DTW, LSM simulators, the SpiNNaker integer core and a kinematics product";
    register_dtw(m);
    register_spinnaker(m);
    register_lsm(m);
    register_kinematics(m);
}
