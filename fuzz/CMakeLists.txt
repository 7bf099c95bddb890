# Fuzzing (issue #10; fuzz/README.md). Two parts:
#  - tongs_fuzz: the check functions (fuzz/targets.h), plain C++ built by any compiler, so
#    tests/fuzz replays the committed regression inputs in the normal (gcc) test suite;
#  - with TONGS_FUZZ=ON (clang only; scripts/fuzz configures it): one libFuzzer binary per
#    surface, fuzz_<name>, linked with -fsanitize=fuzzer. The libraries get
#    -fsanitize=fuzzer-no-link,address,undefined through TONGS_SANITIZE (scripts/fuzz).
# Not installed and not exported: it is a test harness, not part of the library API.
option(TONGS_FUZZ "Build the libFuzzer targets (clang; scripts/fuzz)" OFF)
file(GLOB TONGS_FUZZ_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM TONGS_FUZZ_SRC ${CMAKE_CURRENT_SOURCE_DIR}/driver.cc)
add_library(tongs_fuzz STATIC ${TONGS_FUZZ_SRC})
add_library(tongs::fuzz ALIAS tongs_fuzz)
target_include_directories(tongs_fuzz PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tongs_fuzz PUBLIC tongs::geometry tongs::engine tongs::nn tongs::robot tongs::sim)
tongs_set_target_properties(tongs_fuzz)

if(TONGS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TONGS_FUZZ=ON needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # kernels/collision.cc passes 8-float GCC vectors by value: gcc lowers them without AVX,
  # clang 14 rejects it ("changes the ABI"). The fuzz build (this machine's kind, Zen 5) compiles
  # that one file with AVX; the gcc builds are untouched.
  set_source_files_properties(${PROJECT_SOURCE_DIR}/kernels/collision.cc DIRECTORY ${PROJECT_SOURCE_DIR}/kernels
                              PROPERTIES COMPILE_OPTIONS -mavx)
  set(TONGS_FUZZ_TARGETS
    pcd:FuzzPcd ply:FuzzPly depth_png:FuzzDepthPng depth_npy:FuzzDepthNpy config_yaml:FuzzConfigYaml
    weights:FuzzWeights grasp_json:FuzzGraspJson eval_record:FuzzEvalRecord rtde:FuzzRtde dashboard:FuzzDashboard
    primary:FuzzPrimary modbus:FuzzModbus)
  add_custom_target(fuzz_all)
  add_executable(fuzz_seed_tool tools/seed_tool.cc)  # seeds from the product's own encoders
  target_link_libraries(fuzz_seed_tool PRIVATE tongs::fuzz)
  tongs_set_target_properties(fuzz_seed_tool)
  add_dependencies(fuzz_all fuzz_seed_tool)
  foreach(entry ${TONGS_FUZZ_TARGETS})
    string(REPLACE ":" ";" parts ${entry})
    list(GET parts 0 name)
    list(GET parts 1 fn)
    add_executable(fuzz_${name} driver.cc)
    target_compile_definitions(fuzz_${name} PRIVATE TONGS_FUZZ_TARGET=${fn})
    target_link_libraries(fuzz_${name} PRIVATE tongs::fuzz)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    tongs_set_target_properties(fuzz_${name})
    add_dependencies(fuzz_all fuzz_${name})
  endforeach()
endif()
