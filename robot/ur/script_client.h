// Secondary client interface (TCP 30002, robot-protocols §3): sends URScript programs and drains
// the 10 Hz ROBOT_STATE stream in a reader thread (parsed for robot mode / protective stop; a
// client that stops reading would eventually block the controller's sender).
#pragma once

#include <atomic>
#include <mutex>
#include <string>
#include <thread>

#include "robot/net.h"
#include "robot/ur/ur_protocol.h"

namespace tongs::robot::ur {

class ScriptClient {
 public:
  ~ScriptClient() { Disconnect(); }
  RobotStatus Connect(const std::string& host, uint16_t port, Millis timeout);
  void Disconnect();
  bool connected() const { return alive_.load(); }
  /// Sends a URScript program (`def ...: ... end\n`) or one special line ("power on").
  RobotStatus Send(const std::string& script, Millis timeout);
  primary::State state() const;
  RobotError last_error() const;

 private:
  void ReaderLoop();
  net::Socket socket_;
  std::thread reader_;
  std::atomic<bool> alive_{false}, stop_{false};
  std::mutex send_mu_;
  mutable std::mutex mu_;
  primary::State state_;
  RobotError error_;
};

}  // namespace tongs::robot::ur
