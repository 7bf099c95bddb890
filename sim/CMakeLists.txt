# sim: procedural and mesh scenes, Kinect-like depth rendering (Embree), grasp trials (MuJoCo),
# evaluation protocols, dataset generation.
tongs_glob(TONGS_SIM_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(sim SOURCES ${TONGS_SIM_SRC}
  PUBLIC_DEPS tongs::geometry tongs::kernels tongs::nn tongs::engine
  PRIVATE_DEPS embree mujoco::mujoco TBB::tbb nlohmann_json::nlohmann_json)
