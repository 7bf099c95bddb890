#include "robot/robot_url.h"

#include <charconv>
#include <string>

namespace tongs::robot {
namespace {

RobotStatus SplitHostPort(std::string_view rest, std::string_view url, std::string& host, int& port) {
  const size_t colon = rest.rfind(':');
  host = std::string(rest.substr(0, colon));
  if (host.empty()) return MakeRobotError(RobotErrorCode::kInvalidArgument, "no host in '", url, "'");
  if (colon != std::string_view::npos) {
    const std::string_view p = rest.substr(colon + 1);
    int v = 0;
    auto [ptr, ec] = std::from_chars(p.data(), p.data() + p.size(), v);
    if (ec != std::errc() || ptr != p.data() + p.size() || v <= 1 || v > 65531)
      return MakeRobotError(RobotErrorCode::kInvalidArgument, "bad port '", p, "' in '", url, "'");
    port = v;
  }
  return {};
}

}  // namespace

RobotStatus ParseArmUrl(std::string_view url, ur::Ur5Config& config) {
  constexpr std::string_view scheme = "ur5://";
  if (url.substr(0, scheme.size()) != scheme)
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "arm URL must start with ur5://, got '", url, "'");
  std::string host;
  int base = 30000;
  if (auto st = SplitHostPort(url.substr(scheme.size()), url, host, base); !st) return st;
  config.host = host;
  config.SetPortsFromBase(base);
  return {};
}

RobotStatus ParseGripperUrl(std::string_view url, robotiq::RobotiqConfig& config) {
  std::string_view rest;
  if (url.substr(0, 12) == "robotiq3f://") {
    config.model = robotiq::Model::k3Finger;
    rest = url.substr(12);
  } else if (url.substr(0, 12) == "robotiq2f://") {
    config.model = robotiq::Model::k2F85;
    rest = url.substr(12);
  } else {
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "gripper URL must start with robotiq3f:// or robotiq2f://, got '", url, "'");
  }
  std::string host;
  int port = 502;
  if (auto st = SplitHostPort(rest, url, host, port); !st) return st;
  config.host = host;
  config.port = port;
  return {};
}

}  // namespace tongs::robot
