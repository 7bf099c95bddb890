// UR Dashboard server client (TCP 29999, robot-protocols §2): one ASCII command line in, one
// reply line out, banner on connect, one request in flight (mutex). "Command, then wait for
// state" helpers follow URCL's DashboardClient (§2.2). Never blocks past its timeout.
#pragma once

#include <mutex>
#include <optional>
#include <string>

#include "robot/arm.h"
#include "robot/net.h"

namespace tongs::robot::ur {

class DashboardClient {
 public:
  /// Connects and reads the banner "Connected: Universal Robots Dashboard Server".
  RobotStatus Connect(const std::string& host, uint16_t port, Millis timeout);
  void Disconnect();
  bool connected() const;

  /// Sends `command` and returns the reply line (without newline). On a timeout or a protocol
  /// error the connection is dropped, so a late reply never answers the next command.
  RobotResult<std::string> Command(const std::string& command, Millis timeout);

  RobotResult<RobotMode> GetRobotMode(Millis timeout);    ///< "Robotmode: RUNNING"
  RobotResult<SafetyMode> GetSafetyMode(Millis timeout);  ///< "Safetymode: NORMAL"
  /// power on -> wait Robotmode IDLE/RUNNING.
  RobotStatus PowerOn(Millis timeout);
  /// brake release -> wait Robotmode RUNNING.
  RobotStatus BrakeRelease(Millis timeout);
  /// unlock protective stop, retrying the "Cannot unlock ... until 5s" refusal until timeout.
  RobotStatus UnlockProtectiveStop(Millis timeout);
  RobotStatus Play(Millis timeout);  ///< play -> "Starting program"
  RobotStatus Stop(Millis timeout);  ///< stop -> "Stopped"

 private:
  RobotResult<std::string> CommandLocked(const std::string& command, Millis timeout);
  RobotStatus Expect(const std::string& command, const std::string& reply_prefix, Millis timeout);
  mutable std::mutex mu_;
  net::Socket socket_;
  net::LineReader reader_;
};

/// Parses "Robotmode: RUNNING" / "Safetymode: PROTECTIVE_STOP" (names of §2.1).
std::optional<RobotMode> ParseRobotMode(std::string_view name);
std::optional<SafetyMode> ParseSafetyMode(std::string_view name);

}  // namespace tongs::robot::ur
