// robot::Gripper — the coarse, virtual gripper interface (Robotiq 3-Finger in pinch mode and
// 2F-85 in robot/robotiq/). Positions, speeds and forces are fractions of the device range so the
// executor is gripper-agnostic: position 0 = fully open, 1 = fully closed (Robotiq rPR 0..255).
// Every call takes a timeout; faults come back as RobotError (kGripperFault names gFLT).
#pragma once

#include <cstdint>

#include "robot/robot_error.h"

namespace tongs::robot {

/// Object detection as the gripper reports it (Robotiq gDTx / gOBJ, robot-protocols §9.4, §10).
enum class ObjectStatus : uint8_t {
  kMoving = 0,           ///< fingers in motion toward the request
  kContactOpening = 1,   ///< stopped by contact while opening
  kContactClosing = 2,   ///< stopped by contact while closing: an object is held
  kAtRequest = 3,        ///< reached the requested position: no object in between
};

struct GripperStatus {
  bool activated = false;     ///< activation complete (3F gIMC == 3, 2F gSTA == 3)
  bool moving = false;        ///< go-to active and not yet stopped
  ObjectStatus object = ObjectStatus::kAtRequest;
  double position = 0;        ///< actual position, 0 open .. 1 closed
  double requested = 0;       ///< position-request echo, 0 .. 1
  uint8_t fault = 0;          ///< raw gFLT (0 = none)
  bool object_detected() const {
    return object == ObjectStatus::kContactClosing || object == ObjectStatus::kContactOpening;
  }
};

/// One motion request. Fractions in [0, 1].
struct GripCommand {
  double position = 1.0;  ///< 0 open .. 1 closed
  double speed = 0.5;     ///< 0 slowest .. 1 fastest
  double force = 0.5;     ///< 0 weakest .. 1 strongest
};

class Gripper {
 public:
  virtual ~Gripper() = default;
  virtual RobotStatus Connect(Millis timeout) = 0;
  virtual void Disconnect() = 0;
  /// Reset (clears faults) then activation; waits until activation completes.
  virtual RobotStatus Activate(Millis timeout) = 0;
  /// Moves to `cmd.position` and waits until the fingers stop; the returned status tells
  /// whether an object stopped them (object_detected()).
  virtual RobotResult<GripperStatus> Move(const GripCommand& cmd, Millis timeout) = 0;
  RobotResult<GripperStatus> Open(double speed, double force, Millis timeout) {
    return Move({0.0, speed, force}, timeout);
  }
  RobotResult<GripperStatus> Close(double speed, double force, Millis timeout) {
    return Move({1.0, speed, force}, timeout);
  }
  /// Polls the status once. A gripper fault is returned as kGripperFault.
  virtual RobotResult<GripperStatus> Status(Millis timeout) = 0;
  /// Stops the fingers where they are (clears go-to); keeps activation, never drops a part.
  virtual RobotStatus Halt(Millis timeout) = 0;
};

}  // namespace tongs::robot
