# robot: abstract Arm/Gripper, UR5 (RTDE/URScript/dashboard) and Robotiq (Modbus TCP) backends,
# UR5 kinematics, pick executor, loopback controller simulators.
# robot/ uses only geometry's header-only core (types.h, error.h, config_fields.h), so it links
# Eigen rather than tongs_geometry: that keeps PCL/OpenNI (geometry/io) out of the robot test
# binary, whose TSan run would otherwise trip on OpenNI2's uninstrumented static initialisers
# (sanitizer builds drop --as-needed). The executor takes its own GraspToExecute, so robot/
# builds and tests independently of the engine.
find_package(Threads REQUIRED)
tongs_glob(TONGS_ROBOT_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(robot SOURCES ${TONGS_ROBOT_SRC}
  PUBLIC_DEPS Eigen3::Eigen Threads::Threads
  PRIVATE_DEPS PkgConfig::MODBUS nlohmann_json::nlohmann_json)
