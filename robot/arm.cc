#include "robot/arm.h"

#include <cmath>

namespace tongs::robot {

RobotErrorCode SafetyModeError(SafetyMode m) {
  switch (m) {
    case SafetyMode::kNormal:
    case SafetyMode::kReduced: return RobotErrorCode::kNone;
    case SafetyMode::kProtectiveStop:
    case SafetyMode::kSafeguardStop: return RobotErrorCode::kProtectiveStop;
    case SafetyMode::kSystemEmergencyStop:
    case SafetyMode::kRobotEmergencyStop: return RobotErrorCode::kEmergencyStop;
    case SafetyMode::kViolation:
    case SafetyMode::kFault: return RobotErrorCode::kSafetyFault;
    case SafetyMode::kRecovery:
    case SafetyMode::kUnknown: return RobotErrorCode::kNotReady;
  }
  return RobotErrorCode::kNotReady;
}

const char* RobotModeName(RobotMode m) {
  switch (m) {
    case RobotMode::kNoController: return "NO_CONTROLLER";
    case RobotMode::kDisconnected: return "DISCONNECTED";
    case RobotMode::kConfirmSafety: return "CONFIRM_SAFETY";
    case RobotMode::kBooting: return "BOOTING";
    case RobotMode::kPowerOff: return "POWER_OFF";
    case RobotMode::kPowerOn: return "POWER_ON";
    case RobotMode::kIdle: return "IDLE";
    case RobotMode::kBackdrive: return "BACKDRIVE";
    case RobotMode::kRunning: return "RUNNING";
    case RobotMode::kUpdatingFirmware: return "UPDATING_FIRMWARE";
  }
  return "UNKNOWN";
}

const char* SafetyModeName(SafetyMode m) {
  switch (m) {
    case SafetyMode::kUnknown: return "UNKNOWN";
    case SafetyMode::kNormal: return "NORMAL";
    case SafetyMode::kReduced: return "REDUCED";
    case SafetyMode::kProtectiveStop: return "PROTECTIVE_STOP";
    case SafetyMode::kRecovery: return "RECOVERY";
    case SafetyMode::kSafeguardStop: return "SAFEGUARD_STOP";
    case SafetyMode::kSystemEmergencyStop: return "SYSTEM_EMERGENCY_STOP";
    case SafetyMode::kRobotEmergencyStop: return "ROBOT_EMERGENCY_STOP";
    case SafetyMode::kViolation: return "VIOLATION";
    case SafetyMode::kFault: return "FAULT";
  }
  return "UNKNOWN";
}

RobotStatus CheckMotionLimits(const MotionLimits& l) {
  // ur_rtde's argument sanity ranges (robot-protocols §6), not the arm's physical limits.
  auto bad = [](double v, double hi) { return !(std::isfinite(v) && v > 0 && v <= hi); };
  if (bad(l.joint_speed_rad_s, 3.14))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "joint_speed_rad_s must be in (0, 3.14], got ", l.joint_speed_rad_s);
  if (bad(l.joint_accel_rad_s2, 40))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "joint_accel_rad_s2 must be in (0, 40], got ", l.joint_accel_rad_s2);
  if (bad(l.tool_speed_m_s, 3))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "tool_speed_m_s must be in (0, 3], got ", l.tool_speed_m_s);
  if (bad(l.tool_accel_m_s2, 150))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "tool_accel_m_s2 must be in (0, 150], got ", l.tool_accel_m_s2);
  return {};
}

}  // namespace tongs::robot
