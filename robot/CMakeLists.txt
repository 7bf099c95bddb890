# robot: abstract Arm/Gripper, UR5 (RTDE/URScript/dashboard) and Robotiq (Modbus TCP) backends,
# UR5 kinematics, pick executor, loopback controller simulators.
find_package(Threads REQUIRED)
tongs_glob(TONGS_ROBOT_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(robot SOURCES ${TONGS_ROBOT_SRC}
  PUBLIC_DEPS tongs::geometry tongs::engine Threads::Threads
  PRIVATE_DEPS PkgConfig::MODBUS)
