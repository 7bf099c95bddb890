// Device addresses for the CLI: ur5://HOST[:BASE] and robotiq3f://HOST[:PORT] /
// robotiq2f://HOST[:PORT]. For the arm, BASE plays the role of 30000 in the controller's port
// layout (Dashboard BASE-1, secondary BASE+2, RTDE BASE+4), so ur5://10.0.0.2 uses the standard
// ports and ur5://127.0.0.1:40000 reaches `tongs sim-robot --ur-base-port 40000`.
#pragma once

#include <string_view>

#include "robot/robot_error.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/ur/ur5_arm.h"

namespace tongs::robot {

/// Parses ur5://HOST[:BASE] into `config` (host and ports); kInvalidArgument on a bad URL.
RobotStatus ParseArmUrl(std::string_view url, ur::Ur5Config& config);
/// Parses robotiq3f:// or robotiq2f://HOST[:PORT] (default port 502) into `config`.
RobotStatus ParseGripperUrl(std::string_view url, robotiq::RobotiqConfig& config);

}  // namespace tongs::robot
