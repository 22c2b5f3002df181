cmake_minimum_required(VERSION 3.18)
project(lsmarm_kernel LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
find_package(Threads REQUIRED)

file(GLOB KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_kernel ${KERNEL_SOURCES})
# Bitwise agreement with the numpy/Brian2 references needs IEEE float64 without contraction
# (lsmarm.backends.native): no FMA contraction, no -ffast-math.
target_compile_options(_kernel PRIVATE -O3 -ffp-contract=off -fno-fast-math -Wall)
target_link_libraries(_kernel PRIVATE Threads::Threads)
install(TARGETS _kernel DESTINATION lsmarm)
