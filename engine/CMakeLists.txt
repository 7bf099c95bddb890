# engine: the Planner (public API), config, Workspace, selection, deadlines, stage timers.
tongs_glob(TONGS_ENGINE_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(engine SOURCES ${TONGS_ENGINE_SRC}
  PUBLIC_DEPS tongs::geometry tongs::kernels tongs::nn
  PRIVATE_DEPS yaml-cpp TBB::tbb)

# Embed models/default.tnn (the project's own trained weights) when present.
set(TONGS_DEFAULT_MODEL ${PROJECT_SOURCE_DIR}/models/default.tnn)
if(EXISTS ${TONGS_DEFAULT_MODEL})
  set_source_files_properties(default_model.cc PROPERTIES
    COMPILE_DEFINITIONS "TONGS_DEFAULT_MODEL_FILE=${TONGS_DEFAULT_MODEL}"
    OBJECT_DEPENDS ${TONGS_DEFAULT_MODEL})
  message(STATUS "tongs: embedding ${TONGS_DEFAULT_MODEL}")
else()
  message(STATUS "tongs: no models/default.tnn; the Planner needs model.path")
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/models)
