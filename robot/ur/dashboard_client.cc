#include "robot/ur/dashboard_client.h"

#include <algorithm>
#include <chrono>
#include <thread>

namespace tongs::robot::ur {
namespace {
using Clock = std::chrono::steady_clock;
constexpr std::string_view kBanner = "Connected: Universal Robots Dashboard Server";
Millis Left(Clock::time_point deadline) {
  return std::max(Millis(0), std::chrono::duration_cast<Millis>(deadline - Clock::now()));
}
}  // namespace

std::optional<RobotMode> ParseRobotMode(std::string_view n) {
  for (int v = -1; v <= 8; ++v) {
    const auto m = static_cast<RobotMode>(v);
    if (n == RobotModeName(m)) return m;
  }
  return std::nullopt;
}
std::optional<SafetyMode> ParseSafetyMode(std::string_view n) {
  for (int v = 0; v <= 9; ++v) {
    const auto m = static_cast<SafetyMode>(v);
    if (n == SafetyModeName(m)) return m;
  }
  return std::nullopt;
}

RobotStatus DashboardClient::Connect(const std::string& host, uint16_t port, Millis timeout) {
  std::lock_guard lock(mu_);
  socket_.Close();
  reader_.Clear();
  auto s = net::Connect(host, port, timeout);
  if (!s) return s.error();
  socket_ = std::move(*s);
  // URCL allows 10 s for the banner; we take the caller's budget.
  auto banner = reader_.ReadLine(socket_.fd(), timeout);
  if (!banner) {
    socket_.Close();
    return MakeRobotError(banner.error().code, "dashboard banner: ", banner.error().message);
  }
  if (*banner != kBanner) {
    socket_.Close();
    return MakeRobotError(RobotErrorCode::kProtocol, "dashboard banner unexpected: '", *banner, "'");
  }
  return {};
}

void DashboardClient::Disconnect() {
  std::lock_guard lock(mu_);
  socket_.Close();
}

bool DashboardClient::connected() const {
  std::lock_guard lock(mu_);
  return socket_.valid();
}

RobotResult<std::string> DashboardClient::CommandLocked(const std::string& command, Millis timeout) {
  if (!socket_.valid()) return MakeRobotError(RobotErrorCode::kConnection, "dashboard not connected");
  if (auto st = net::SendAll(socket_.fd(), command + "\n", timeout); !st) {
    socket_.Close();
    return MakeRobotError(st.error().code, "dashboard '", command, "': ", st.error().message);
  }
  auto line = reader_.ReadLine(socket_.fd(), timeout);
  if (!line) {
    socket_.Close();
    reader_.Clear();
    return MakeRobotError(line.error().code, "dashboard '", command, "': ", line.error().message);
  }
  return line;
}

RobotResult<std::string> DashboardClient::Command(const std::string& command, Millis timeout) {
  std::lock_guard lock(mu_);
  return CommandLocked(command, timeout);
}

RobotStatus DashboardClient::Expect(const std::string& command, const std::string& prefix, Millis timeout) {
  auto r = Command(command, timeout);
  if (!r) return r.error();
  if (r->rfind(prefix, 0) != 0)
    return MakeRobotError(RobotErrorCode::kRefused, "dashboard '", command, "' answered '", *r, "'");
  return {};
}

RobotResult<RobotMode> DashboardClient::GetRobotMode(Millis timeout) {
  auto r = Command("robotmode", timeout);
  if (!r) return r.error();
  constexpr std::string_view p = "Robotmode: ";
  if (r->rfind(p, 0) != 0) return MakeRobotError(RobotErrorCode::kProtocol, "robotmode reply '", *r, "'");
  auto m = ParseRobotMode(std::string_view(*r).substr(p.size()));
  if (!m) return MakeRobotError(RobotErrorCode::kProtocol, "unknown robot mode in '", *r, "'");
  return *m;
}

RobotResult<SafetyMode> DashboardClient::GetSafetyMode(Millis timeout) {
  auto r = Command("safetymode", timeout);
  if (!r) return r.error();
  constexpr std::string_view p = "Safetymode: ";
  if (r->rfind(p, 0) != 0) return MakeRobotError(RobotErrorCode::kProtocol, "safetymode reply '", *r, "'");
  auto m = ParseSafetyMode(std::string_view(*r).substr(p.size()));
  if (!m) return MakeRobotError(RobotErrorCode::kProtocol, "unknown safety mode in '", *r, "'");
  return *m;
}

namespace {
template <class Pred>
RobotStatus PollMode(DashboardClient& d, Clock::time_point deadline, const char* what, Pred done) {
  for (;;) {
    auto m = d.GetRobotMode(std::max(Millis(1), Left(deadline)));
    if (!m) return m.error();
    if (done(*m)) return {};
    if (Clock::now() >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, what, ": robot mode still ", RobotModeName(*m));
    std::this_thread::sleep_for(Millis(50));
  }
}
}  // namespace

RobotStatus DashboardClient::PowerOn(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (auto st = Expect("power on", "Powering on", timeout); !st) return st;
  return PollMode(*this, deadline, "power on", [](RobotMode m) { return m == RobotMode::kIdle || m == RobotMode::kRunning; });
}

RobotStatus DashboardClient::BrakeRelease(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (auto st = Expect("brake release", "Brake releasing", timeout); !st) return st;
  return PollMode(*this, deadline, "brake release", [](RobotMode m) { return m == RobotMode::kRunning; });
}

RobotStatus DashboardClient::UnlockProtectiveStop(Millis timeout) {
  // robot-protocols §2.1 / §8: refused until 5 s after the stop; retry until the budget ends.
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    auto r = Command("unlock protective stop", std::max(Millis(1), Left(deadline)));
    if (!r) return r.error();
    if (r->rfind("Protective stop releasing", 0) == 0) break;
    if (r->rfind("Cannot unlock protective stop", 0) != 0)
      return MakeRobotError(RobotErrorCode::kRefused, "unlock protective stop answered '", *r, "'");
    if (Clock::now() + Millis(250) >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, "unlock protective stop still refused: '", *r, "'");
    std::this_thread::sleep_for(Millis(250));
  }
  (void)Command("close safety popup", std::max(Millis(1), Left(deadline)));
  return PollMode(*this, deadline, "unlock protective stop", [](RobotMode m) { return m == RobotMode::kRunning; });
}

RobotStatus DashboardClient::Play(Millis timeout) { return Expect("play", "Starting program", timeout); }
RobotStatus DashboardClient::Stop(Millis timeout) { return Expect("stop", "Stopped", timeout); }

}  // namespace tongs::robot::ur
