# One Google Benchmark binary per library: bench/<lib>_*.cc -> tongs_<lib>_bench.
# Results and the machine they ran on: bench/RESULTS.md.
foreach(lib geometry kernels nn engine sim)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${lib}_*.cc)
  if(srcs)
    add_executable(tongs_${lib}_bench ${srcs})
    target_link_libraries(tongs_${lib}_bench PRIVATE tongs::${lib} tongs::sim benchmark::benchmark TBB::tbb)
    target_include_directories(tongs_${lib}_bench PRIVATE ${PROJECT_SOURCE_DIR})
    get_filename_component(shared ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
    target_compile_definitions(tongs_${lib}_bench PRIVATE TONGS_SHARED_DIR="${shared}")
    tongs_set_target_properties(tongs_${lib}_bench)
  endif()
endforeach()
