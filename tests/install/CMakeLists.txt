# The installable package: install this build tree into a scratch prefix, then configure and
# build a tiny downstream project against it with find_package(tongs).
set(prefix ${CMAKE_BINARY_DIR}/install-test/prefix)
set(downstream_build ${CMAKE_BINARY_DIR}/install-test/build)
add_test(NAME install.find_package
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${CMAKE_BINARY_DIR} -DPREFIX=${prefix}
    -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/downstream -DDOWNSTREAM_BUILD=${downstream_build}
    -DGENERATOR=${CMAKE_GENERATOR} -DCXX=${CMAKE_CXX_COMPILER}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_downstream.cmake)
set_tests_properties(install.find_package PROPERTIES LABELS install TIMEOUT 600)
