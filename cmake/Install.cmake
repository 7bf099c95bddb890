# find_package(tongs) from a downstream project: targets tongs::geometry ... tongs::engine.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

get_property(libs GLOBAL PROPERTY TONGS_LIBRARIES)
install(TARGETS ${libs} EXPORT tongsTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(dir geometry kernels nn engine robot sim)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/ DESTINATION include/tongs/${dir}
          FILES_MATCHING PATTERN "*.h")
endforeach()
install(EXPORT tongsTargets NAMESPACE tongs:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tongs)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/tongsConfig.cmake.in
  ${PROJECT_BINARY_DIR}/tongsConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tongs)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/tongsConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/tongsConfig.cmake ${PROJECT_BINARY_DIR}/tongsConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tongs)
