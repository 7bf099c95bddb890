# The tongs CLI (CLI11): one file per subcommand, registered in main.cc.
tongs_glob(TONGS_TOOLS_SRC ${CMAKE_CURRENT_SOURCE_DIR})
add_executable(tongs ${TONGS_TOOLS_SRC})
target_link_libraries(tongs PRIVATE tongs::engine tongs::sim tongs::robot CLI11::CLI11
  nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp TBB::tbb)
target_include_directories(tongs PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
tongs_set_target_properties(tongs)
install(TARGETS tongs RUNTIME DESTINATION bin)
