# robot: abstract Arm/Gripper, UR5 (RTDE/URScript/dashboard) and Robotiq (Modbus TCP) backends,
# UR5 kinematics, pick executor, loopback controller simulators.
# Only geometry is needed (types, Expected, config convention): the executor takes its own
# GraspToExecute, so robot/ builds and tests independently of the engine.
find_package(Threads REQUIRED)
tongs_glob(TONGS_ROBOT_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(robot SOURCES ${TONGS_ROBOT_SRC}
  PUBLIC_DEPS tongs::geometry Threads::Threads
  PRIVATE_DEPS PkgConfig::MODBUS)
