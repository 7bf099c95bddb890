// robot::Arm — the coarse, virtual arm interface (STYLE.md §10: virtual calls only at slow
// boundaries, a few calls a second). The UR5 backend lives in robot/ur/. Every call takes a
// timeout and returns RobotResult/RobotStatus; none throws, none blocks past its timeout.
//
// Frames: poses are T_base_flange, the tool flange (DH frame 6) in the controller base frame
// (robot-protocols §11.2). The backend runs with a zero controller TCP, so the flange is what
// the controller moves; tool offsets (T_flange_tcp) are applied by the caller (pick executor).
#pragma once

#include <array>
#include <cstdint>

#include "geometry/types.h"
#include "robot/robot_error.h"

namespace tongs::robot {

using Joints = std::array<double, 6>;  ///< base, shoulder, elbow, wrist1, wrist2, wrist3 [rad]

/// UR robot mode (robot-protocols §3.4); values are the controller's.
enum class RobotMode : int8_t {
  kNoController = -1, kDisconnected = 0, kConfirmSafety = 1, kBooting = 2, kPowerOff = 3,
  kPowerOn = 4, kIdle = 5, kBackdrive = 6, kRunning = 7, kUpdatingFirmware = 8,
};
/// UR safety mode (robot-protocols §3.4).
enum class SafetyMode : int8_t {
  kUnknown = 0, kNormal = 1, kReduced = 2, kProtectiveStop = 3, kRecovery = 4,
  kSafeguardStop = 5, kSystemEmergencyStop = 6, kRobotEmergencyStop = 7, kViolation = 8,
  kFault = 9,
};

/// Maps a safety mode to the error a motion call reports (kNone for NORMAL / REDUCED).
RobotErrorCode SafetyModeError(SafetyMode mode);
const char* RobotModeName(RobotMode mode);    ///< "RUNNING", as the Dashboard spells it
const char* SafetyModeName(SafetyMode mode);  ///< "PROTECTIVE_STOP", ...

struct ArmState {
  double timestamp_s = 0;               ///< controller time [s]
  Joints q{};                           ///< actual joint positions [rad]
  Isometry3 T_base_flange = Isometry3::Identity();  ///< actual_TCP_pose (zero TCP) [m]
  RobotMode robot_mode = RobotMode::kDisconnected;
  SafetyMode safety_mode = SafetyMode::kUnknown;
  bool program_running = false;         ///< runtime_state == PLAYING
  uint64_t sequence = 0;                ///< count of state packets received (freshness)
};

/// Speeds for moveJ / moveL. Defaults are ur_rtde's (robot-protocols §6).
struct MotionLimits {
  double joint_speed_rad_s = 1.05;   ///< moveJ leading-axis speed [rad/s], (0, 3.14]
  double joint_accel_rad_s2 = 1.4;   ///< moveJ leading-axis acceleration [rad/s^2], (0, 40]
  double tool_speed_m_s = 0.25;      ///< moveL tool speed [m/s], (0, 3]
  double tool_accel_m_s2 = 1.2;      ///< moveL tool acceleration [m/s^2], (0, 150]
};
/// Returns kInvalidArgument naming the field when a limit is out of ur_rtde's ranges.
RobotStatus CheckMotionLimits(const MotionLimits& limits);

/// Streaming modes of the external-control program (robot-protocols §7.1 control modes).
enum class StreamMode : int32_t { kServoJ = 1, kSpeedJ = 2 };

class Arm {
 public:
  virtual ~Arm() = default;

  /// Connects every channel (state stream, command channel, Dashboard) and checks the robot is
  /// powered, brakes released and in normal safety mode; powers up if `power_on` is set.
  virtual RobotStatus Connect(Millis timeout) = 0;
  virtual void Disconnect() = 0;
  virtual bool Connected() const = 0;

  /// The latest state; fails if no fresh state arrived within `timeout`.
  virtual RobotResult<ArmState> State(Millis timeout) = 0;

  /// Blocking joint-space move; returns when the target is reached, a safety stop occurs
  /// (kProtectiveStop ...), the connection drops, or `timeout` passes (then the arm is stopped).
  virtual RobotStatus MoveJ(const Joints& q, const MotionLimits& limits, Millis timeout) = 0;
  /// Blocking straight-line move of the flange to T_base_flange; same contract as MoveJ.
  virtual RobotStatus MoveL(const Isometry3& T_base_flange, const MotionLimits& limits,
                            Millis timeout) = 0;

  /// Starts the streaming program (reverse socket with watchdog); then Servo/Speed every cycle.
  virtual RobotStatus StartStreaming(StreamMode mode, Millis timeout) = 0;
  /// Sets the streamed target: joint positions [rad] (kServoJ) or velocities [rad/s] (kSpeedJ).
  virtual RobotStatus StreamTarget(const Joints& target) = 0;
  virtual RobotStatus StopStreaming(Millis timeout) = 0;

  /// Decelerates and stops any motion or program (stopj). Safe to call in any state.
  virtual RobotStatus Stop(Millis timeout) = 0;
  /// Protective-stop recovery through the Dashboard: waits out the 5 s rule (bounded by
  /// `timeout`), unlocks, closes the popup, and checks the robot is RUNNING/NORMAL again.
  virtual RobotStatus RecoverProtectiveStop(Millis timeout) = 0;
};

}  // namespace tongs::robot
