# engine: the Planner (public API), config, Workspace, selection, deadlines, stage timers.
tongs_glob(TONGS_ENGINE_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(engine SOURCES ${TONGS_ENGINE_SRC}
  PUBLIC_DEPS tongs::geometry tongs::kernels tongs::nn
  PRIVATE_DEPS yaml-cpp TBB::tbb)
