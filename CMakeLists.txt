cmake_minimum_required(VERSION 3.22)
project(tongs VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Robust 6-DoF grasp detection in clutter (improved GPD, HCR'18)")

# Default the build type only if the user gave none (kiss-icp forces it; we do not).
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TONGS_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TONGS_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(TONGS_BUILD_PYTHON "Build the pybind11 module" OFF)
option(TONGS_NATIVE "Compile with -march=native (off: SIMD comes from runtime dispatch)" OFF)
option(TONGS_WERROR "Treat warnings as errors (CI turns this on)" OFF)
set(TONGS_SANITIZE "" CACHE STRING "Sanitizers: address|undefined|thread, comma separated")

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(CompilerOptions)
include(Dependencies)

add_subdirectory(geometry)
add_subdirectory(kernels)
add_subdirectory(nn)
add_subdirectory(engine)
add_subdirectory(robot)
add_subdirectory(sim)
add_subdirectory(tools)
add_subdirectory(examples)
if(TONGS_FUZZ OR TONGS_BUILD_TESTS)
  add_subdirectory(fuzz)  # check functions for tests/fuzz; libFuzzer binaries with TONGS_FUZZ
endif()

if(TONGS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TONGS_BUILD_BENCH)
  add_subdirectory(bench)
endif()

include(Install)

if(TONGS_BUILD_PYTHON)
  add_subdirectory(python)
endif()
