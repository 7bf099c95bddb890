# One GoogleTest binary per library, mirroring the tree: tests/<lib>/*.cc -> tongs_<lib>_tests.
# Tests read fixtures from ../shared (beside the project root, in CI too) via TONGS_SHARED_DIR.
include(GoogleTest)
get_filename_component(TONGS_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)

function(tongs_add_test_suite lib)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${lib}/*.cc)
  if(NOT srcs)
    return()
  endif()
  add_executable(tongs_${lib}_tests ${srcs})
  target_link_libraries(tongs_${lib}_tests PRIVATE tongs::${lib} ${ARG_DEPS} GTest::gtest_main GTest::gmock)
  target_include_directories(tongs_${lib}_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(tongs_${lib}_tests PRIVATE
    TONGS_SHARED_DIR="${TONGS_SHARED_DIR}" TONGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  tongs_set_target_properties(tongs_${lib}_tests)
  # One label per suite, the library's name: gtest_discover_tests (CMake 3.25) writes list-valued
  # properties unquoted into its generated script, so a second label would become a property name.
  # The tsan test preset selects the suites by these names.
  set(labels ${lib})
  # Under ThreadSanitizer the tests are listed when ctest runs (with the tsan preset's
  # TSAN_OPTIONS and its suppressions of third-party libraries), not at build time.
  set(discovery POST_BUILD)
  if(TONGS_SANITIZE MATCHES "thread")
    set(discovery PRE_TEST)
  endif()
  gtest_discover_tests(tongs_${lib}_tests DISCOVERY_TIMEOUT 120 DISCOVERY_MODE ${discovery}
    PROPERTIES LABELS "${labels}" ENVIRONMENT "TONGS_SHARED_DIR=${TONGS_SHARED_DIR}")
endfunction()

tongs_add_test_suite(geometry DEPS TBB::tbb)
tongs_add_test_suite(kernels DEPS TBB::tbb embree)
tongs_add_test_suite(nn DEPS hwy::hwy)
tongs_add_test_suite(engine DEPS tongs::sim yaml-cpp nlohmann_json::nlohmann_json)
tongs_add_test_suite(robot)  # std::thread code: the tsan preset runs it
tongs_add_test_suite(sim DEPS mujoco::mujoco embree)
tongs_add_test_suite(fuzz)  # replays fuzz/regressions/ through the fuzz check functions
add_subdirectory(python)
add_subdirectory(tools)    # the CLI: exit codes, messages, thread-count independence
add_subdirectory(install)  # find_package(tongs) from a downstream project
