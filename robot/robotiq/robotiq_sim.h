// Loopback Robotiq gripper (3F or 2F) as a Modbus TCP server on 127.0.0.1 (robot-protocols §13):
// FC16 into the output registers, FC04 from the input registers, exception replies for
// out-of-range addresses and unsupported function codes; emulates at update_hz activation
// (gIMC 0 -> 1 -> 3), mode change (gIMC 2), finger motion toward rPR at a speed from rSP,
// contact at a configurable object position (gDTx = 2, gSTA 2), the rule faults 0x05 / 0x06 /
// 0x07, automatic release (0x0B then 0x0F) and reset when rACT falls. Fault injection: a gripper
// fault code, a stalled server (requests unanswered), a dropped client.
#pragma once

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

#include "robot/robot_error.h"
#include "robot/robotiq/robotiq_protocol.h"

namespace tongs::robot::robotiq {

struct RobotiqSimConfig {
  Model model = Model::k3Finger;    ///< emulated model
  std::string host = "127.0.0.1";   ///< bind address (loopback only by default)
  int port = 0;                     ///< 0: ephemeral (tests); `tongs sim-robot` default 15020
  int base_address = 0;             ///< first output and input register (TCP 0)
  double activation_time_s = 0.3;   ///< gIMC 1 -> 3 delay [s] (hardware: ~10-30 s)
  double mode_change_time_s = 0.1;  ///< gIMC 2 -> 3 delay [s]
  double update_hz = 100;           ///< emulation rate [Hz] (the gripper's own register rate)
  double full_stroke_s = 0.5;       ///< 0 -> 255 at full speed [s]; slower speeds scale to 4x
  int object_position = 150;        ///< position byte where the fingers hit an object; <0: none
};

class RobotiqSim {
 public:
  explicit RobotiqSim(const RobotiqSimConfig& config);
  ~RobotiqSim();
  RobotStatus Start();  ///< binds and starts the server and emulation threads
  void Stop();
  uint16_t port() const { return port_; }

  void SetObjectPosition(int position);  ///< <0: nothing between the fingers
  void InjectFault(uint8_t fault);       ///< sets gFLT and freezes motion until reset
  /// Raises `fault` when the n-th go-to request from now arrives (1 = the next one).
  void InjectFaultOnMove(uint8_t fault, int nth);
  void SetStalled(bool stalled);         ///< stop answering requests (client times out)
  void DropClient();                     ///< close the current client connection
  Status status() const;                 ///< current emulated status
  Request request() const;               ///< last request written
  uint64_t requests_served() const { return served_.load(); }

 private:
  void ServeLoop();
  void EmulateLoop();
  void OnRequestLocked(const Request& prev, const Request& now);

  RobotiqSimConfig config_;
  uint16_t port_ = 0;
  std::thread server_, emulator_;
  std::atomic<bool> stop_{false}, stalled_{false}, drop_{false};
  std::atomic<uint64_t> served_{0};
  mutable std::mutex mu_;
  struct Impl;
  Impl* impl_ = nullptr;
};

}  // namespace tongs::robot::robotiq
