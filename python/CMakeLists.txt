# The pybind11 module `tongs` (issue 9): the C++ Planner, cloud IO, the demo scene and drawing,
# reachable from Python with numpy arrays. Included from the top level with
#   if(TONGS_BUILD_PYTHON) add_subdirectory(python) endif()
# Debian's interpreter is the one with numpy/pytest: configure with -DPython3_ROOT_DIR=/usr
# (toolchain.md "Python trap": the pyenv python3 first on PATH has no numpy).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
find_package(pybind11 CONFIG REQUIRED)

# tools/draw.cc is compiled into the tongs executable only; the module compiles it again
# (same source, no move) so Python gets the same pictures as `tongs detect`.
pybind11_add_module(tongs_py MODULE tongs_py.cc ${PROJECT_SOURCE_DIR}/tools/draw.cc)
set_target_properties(tongs_py PROPERTIES OUTPUT_NAME tongs)
target_link_libraries(tongs_py PRIVATE tongs::engine tongs::sim
  opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(tongs_py PRIVATE ${PROJECT_SOURCE_DIR}/tools)
tongs_set_target_properties(tongs_py)

# Into the system interpreter's own site directory (dist-packages for Debian's /usr/bin/python3),
# relative to the install prefix so `cmake --install build --prefix /usr` lands in its sys.path.
if(NOT DEFINED TONGS_PYTHON_INSTALL_DIR)
  # The interpreter's sys.path entry under the install prefix (Debian: /usr/local ->
  # lib/python3.11/dist-packages, /usr -> lib/python3/dist-packages); else its platlib.
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c [=[
import sys, sysconfig, os
pre = os.path.normpath(sys.argv[1])
hits = [p for p in sys.path if p.startswith(pre + "/") and p.endswith("-packages")]
print(os.path.relpath(hits[0] if hits else sysconfig.get_path("platlib", "posix_prefix", vars={"platbase": pre, "base": pre}), pre))
]=] ${CMAKE_INSTALL_PREFIX}
    OUTPUT_VARIABLE _tongs_py_rel OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(TONGS_PYTHON_INSTALL_DIR ${_tongs_py_rel} CACHE STRING "Install dir of the tongs module, relative to the prefix")
endif()
install(TARGETS tongs_py LIBRARY DESTINATION ${TONGS_PYTHON_INSTALL_DIR} COMPONENT python)

if(TONGS_BUILD_TESTS)
  # pytest on the module in the build dir; the CLI comparison test runs `tongs detect` when the
  # tools target exists (TONGS_BIN), and skips otherwise.
  get_filename_component(_tongs_shared ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
  set(_tongs_env "PYTHONPATH=$<TARGET_FILE_DIR:tongs_py>" "TONGS_SHARED_DIR=${_tongs_shared}")
  if(TARGET tongs)
    list(APPEND _tongs_env "TONGS_BIN=$<TARGET_FILE:tongs>")
  endif()
  add_test(NAME python_module
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   ${PROJECT_SOURCE_DIR}/tests/python/test_module.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_module PROPERTIES
    LABELS "python"
    TIMEOUT 300
    ENVIRONMENT "${_tongs_env}")
endif()
