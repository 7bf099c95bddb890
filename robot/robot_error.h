// Errors of the robot layer (STYLE.md §7): faults are normal events on a robot, so every call of
// robot::Arm and robot::Gripper returns Expected<T, RobotError> instead of throwing. RobotError
// converts to tongs::Error (ErrorCode::kRobot) where a caller wants to throw.
#pragma once

#include <chrono>
#include <string>

#include "geometry/config_fields.h"
#include "geometry/error.h"

namespace tongs::robot {

/// Every robot call takes a timeout; none blocks forever.
using Millis = std::chrono::milliseconds;

enum class RobotErrorCode {
  kNone,              ///< default-constructed, never returned as a failure
  kInvalidArgument,   ///< bad call arguments (non-finite pose, speed out of range, ...)
  kConnection,        ///< connection refused, dropped, or never established
  kTimeout,           ///< the peer did not answer or the motion did not finish in time
  kProtocol,          ///< malformed, truncated or unexpected packet / reply
  kRefused,           ///< the controller understood and refused (e.g. Dashboard "Failed to execute")
  kProtectiveStop,    ///< UR safety mode PROTECTIVE_STOP (or safeguard stop)
  kEmergencyStop,     ///< UR safety mode SYSTEM/ROBOT_EMERGENCY_STOP
  kSafetyFault,       ///< UR safety mode VIOLATION / FAULT
  kNotReady,          ///< robot not powered / brakes locked / gripper not activated
  kUnreachable,       ///< no IK solution within joint limits
  kGripperFault,      ///< Robotiq gFLT != 0 (message names the code)
  kNoObject,          ///< the gripper closed fully without detecting an object
  kObjectLost,        ///< an object was held and is no longer detected
  kAborted,           ///< the operation was stopped on request
};

inline constexpr EnumEntry<RobotErrorCode> kRobotErrorCodeNames[] = {
    {"none", RobotErrorCode::kNone},
    {"invalid_argument", RobotErrorCode::kInvalidArgument},
    {"connection", RobotErrorCode::kConnection},
    {"timeout", RobotErrorCode::kTimeout},
    {"protocol", RobotErrorCode::kProtocol},
    {"refused", RobotErrorCode::kRefused},
    {"protective_stop", RobotErrorCode::kProtectiveStop},
    {"emergency_stop", RobotErrorCode::kEmergencyStop},
    {"safety_fault", RobotErrorCode::kSafetyFault},
    {"not_ready", RobotErrorCode::kNotReady},
    {"unreachable", RobotErrorCode::kUnreachable},
    {"gripper_fault", RobotErrorCode::kGripperFault},
    {"no_object", RobotErrorCode::kNoObject},
    {"object_lost", RobotErrorCode::kObjectLost},
    {"aborted", RobotErrorCode::kAborted},
};

struct RobotError {
  RobotErrorCode code = RobotErrorCode::kNone;
  std::string message;  ///< one line naming the cause (device, command, value)

  /// "protective_stop: moveL: safety mode PROTECTIVE_STOP"
  std::string ToString() const {
    return std::string(EnumName(kRobotErrorCodeNames, code)) + ": " + message;
  }
  /// For callers that throw (the CLI): tongs::Error with ErrorCode::kRobot.
  Error ToError() const { return Error(ErrorCode::kRobot, ToString()); }
};

template <class... Args>
RobotError MakeRobotError(RobotErrorCode code, Args&&... args) {
  return RobotError{code, detail::Concat(std::forward<Args>(args)...)};
}

template <class T>
using RobotResult = Expected<T, RobotError>;
using RobotStatus = Expected<void, RobotError>;

}  // namespace tongs::robot
