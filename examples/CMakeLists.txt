# Examples built against the in-tree targets (tests/install builds one against the install tree).
file(GLOB examples CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${examples})
  get_filename_component(name ${src} NAME_WE)
  add_executable(example_${name} ${src})
  target_link_libraries(example_${name} PRIVATE tongs::engine tongs::sim)
  tongs_set_target_properties(example_${name})
endforeach()
