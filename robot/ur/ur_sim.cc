#include "robot/ur/ur_sim.h"

#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "robot/ur/ur_protocol.h"

namespace tongs::robot::ur {
namespace {

using Clock = std::chrono::steady_clock;
enum SessionKind { kDashboard, kSecondary, kRtde };
constexpr int64_t kStopped = 1, kPlaying = 2;  // RTDE runtime_state

std::string Trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}
std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

/// Numbers inside the first [...] of `s`, then keyword args "a=", "v=".
bool ParseVector(const std::string& s, std::array<double, 6>* out) {
  const size_t b = s.find('['), e = s.find(']');
  if (b == std::string::npos || e == std::string::npos || e < b) return false;
  const char* p = s.c_str() + b + 1;
  for (int i = 0; i < 6; ++i) {
    char* end = nullptr;
    (*out)[i] = std::strtod(p, &end);
    if (end == p || !std::isfinite((*out)[i])) return false;
    p = end;
    while (*p == ' ' || *p == ',') ++p;
  }
  return *p == ']';
}
double Keyword(const std::string& s, const char* key, double fallback) {
  const size_t k = s.find(key);
  if (k == std::string::npos) return fallback;
  return std::strtod(s.c_str() + k + std::strlen(key), nullptr);
}

/// Trapezoidal time-scaling of a path of length D with speed v and acceleration a.
struct Profile {
  double D = 0, v = 1, a = 1, duration = 0;
  void Init(double dist, double vel, double acc) {
    D = dist;
    v = vel;
    a = acc;
    duration = (D <= v * v / a) ? 2 * std::sqrt(D / a) : D / v + v / a;
  }
  double Fraction(double t) const {
    if (D <= 0 || t >= duration) return 1.0;
    double s;
    if (D <= v * v / a) {
      const double th = duration / 2;
      s = t < th ? 0.5 * a * t * t : D - 0.5 * a * (duration - t) * (duration - t);
    } else {
      const double ta = v / a;
      if (t < ta) s = 0.5 * a * t * t;
      else if (t < duration - ta) s = 0.5 * a * ta * ta + v * (t - ta);
      else s = D - 0.5 * a * (duration - t) * (duration - t);
    }
    return std::clamp(s / D, 0.0, 1.0);
  }
};

}  // namespace

struct UrSim::Stmt {
  enum Kind { kNop, kMoveJ, kMoveL, kWriteReg, kStopJ, kSleep, kExternal } kind = kNop;
  std::array<double, 6> v{};
  double a = 1, vel = 1, seconds = 0;
  int reg = 0;
  int32_t value = 0;
  std::string host;
  int port = 0;
};

struct UrSim::Ctl {
  double time_s = 0;
  Joints q{}, qd{};
  RobotMode robot_mode = RobotMode::kPowerOff;
  RobotMode mode_target = RobotMode::kPowerOff;
  double mode_timer = 0;
  SafetyMode safety_mode = SafetyMode::kNormal;
  Clock::time_point pstop_time{};
  // Program.
  std::vector<Stmt> prog;
  size_t pc = 0;
  bool running = false;
  bool idle_program = false;  ///< a Dashboard-played .urp: runs until stopped
  std::string name;
  uint64_t program_gen = 0;
  uint64_t programs_received = 0;
  std::string last_error;
  double sleep_left = 0;
  // Motion.
  bool moving = false;
  Stmt::Kind motion_kind = Stmt::kNop;
  Joints q0{}, q1{};
  Isometry3 T0 = Isometry3::Identity(), T1 = Isometry3::Identity();
  Profile profile;
  double t = 0;
  uint64_t motions = 0;
  // Fault arming.
  bool armed = false;
  SimFault armed_fault = SimFault::kProtectiveStop;
  uint64_t armed_motion = 0;
  double armed_fraction = 0.5;
  // External control.
  bool external = false;
  bool external_connected = false;
  int ext_mode = 0;
  Joints ext_target{};
  uint64_t watchdog_trips = 0;
  // Registers.
  std::array<int32_t, 48> out_int{};
  std::array<double, 48> out_double{};
  std::array<int32_t, 48> in_int{};
  std::array<double, 48> in_double{};
  // Dashboard.
  std::string loaded = "tongs.urp";
  // RTDE input ownership: name -> session id (-1: fieldbus).
  std::map<std::string, int> claims;
};

UrSim::UrSim(const UrSimConfig& config) : config_(config), ctl_(new Ctl) {
  ctl_->q = config.initial_q;
  ctl_->robot_mode = config.start_running ? RobotMode::kRunning : RobotMode::kPowerOff;
  ctl_->mode_target = ctl_->robot_mode;
}

UrSim::~UrSim() {
  Stop();
  delete ctl_;
}

RobotStatus UrSim::Start() {
  if (auto st = dashboard_.Listen(config_.host, static_cast<uint16_t>(config_.dashboard_port)); !st) return st;
  if (auto st = secondary_.Listen(config_.host, static_cast<uint16_t>(config_.secondary_port)); !st) return st;
  if (auto st = rtde_.Listen(config_.host, static_cast<uint16_t>(config_.rtde_port)); !st) return st;
  stop_ = false;
  physics_ = std::thread([this] { PhysicsLoop(); });
  acceptors_.emplace_back([this] { AcceptLoop(&dashboard_, kDashboard); });
  acceptors_.emplace_back([this] { AcceptLoop(&secondary_, kSecondary); });
  acceptors_.emplace_back([this] { AcceptLoop(&rtde_, kRtde); });
  return {};
}

void UrSim::Stop() {
  stop_ = true;
  for (auto& t : acceptors_)
    if (t.joinable()) t.join();
  acceptors_.clear();
  if (physics_.joinable()) physics_.join();
  std::vector<std::thread> sessions;
  {
    std::lock_guard lock(threads_mu_);
    sessions.swap(sessions_);
  }
  for (auto& t : sessions)
    if (t.joinable()) t.join();
  dashboard_.Close();
  secondary_.Close();
  rtde_.Close();
}

void UrSim::Spawn(std::thread t) {
  std::lock_guard lock(threads_mu_);
  sessions_.push_back(std::move(t));
}

UrSimState UrSim::state() const {
  std::lock_guard lock(mu_);
  UrSimState s;
  s.q = ctl_->q;
  s.robot_mode = ctl_->robot_mode;
  s.safety_mode = ctl_->safety_mode;
  s.program_running = ctl_->running;
  s.external_control = ctl_->external_connected;
  s.program_name = ctl_->name;
  s.programs_received = ctl_->programs_received;
  s.motions_started = ctl_->motions;
  s.last_script_error = ctl_->last_error;
  s.input_int_register_24 = ctl_->in_int[24];
  s.watchdog_trips = ctl_->watchdog_trips;
  return s;
}

void UrSim::InjectProtectiveStop() {
  std::lock_guard lock(mu_);
  ProtectiveStopLocked();
}

void UrSim::ArmFaultOnMotion(SimFault fault, int nth, double fraction) {
  std::lock_guard lock(mu_);
  ctl_->armed = true;
  ctl_->armed_fault = fault;
  ctl_->armed_motion = ctl_->motions + static_cast<uint64_t>(std::max(1, nth));
  ctl_->armed_fraction = fraction;
}

void UrSim::DropConnections() { ++drop_gen_; }
void UrSim::SetDashboardStall(bool s) { dashboard_stall_ = s; }
void UrSim::ClaimInput(const std::string& name) {
  std::lock_guard lock(mu_);
  ctl_->claims[name] = -1;
}

void UrSim::AcceptLoop(net::Listener* listener, int kind) {
  int next_id = 0;
  while (!stop_) {
    auto c = listener->Accept(Millis(50));
    if (!c) continue;
    const uint64_t gen = drop_gen_.load();
    net::Socket s = std::move(*c);
    switch (kind) {
      case kDashboard: Spawn(std::thread([this, gen](net::Socket x) { DashboardSession(std::move(x), gen); }, std::move(s))); break;
      case kSecondary: Spawn(std::thread([this, gen](net::Socket x) { SecondarySession(std::move(x), gen); }, std::move(s))); break;
      default: {
        const int id = next_id++;
        Spawn(std::thread([this, gen, id](net::Socket x) { RtdeSession(std::move(x), gen, id); }, std::move(s)));
      }
    }
  }
}

// --------------------------------------------------------------------------- controller

void UrSim::ProtectiveStopLocked() {
  // §8: the arm stops, power stays on, the program (and External Control) ends.
  Ctl& c = *ctl_;
  c.safety_mode = SafetyMode::kProtectiveStop;
  c.pstop_time = Clock::now();
  StopProgramLocked();
}

void UrSim::StopProgramLocked() {
  Ctl& c = *ctl_;
  c.running = false;
  c.idle_program = false;
  c.moving = false;
  c.external = false;
  c.qd = {};
  ++c.program_gen;
}

void UrSim::PhysicsLoop() {
  const double dt = 1.0 / config_.physics_hz;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(dt));
  auto next = Clock::now();
  while (!stop_) {
    next += period;
    std::this_thread::sleep_until(next);
    if (Clock::now() > next + std::chrono::milliseconds(200)) next = Clock::now();  // overloaded host
    std::vector<std::pair<std::string, int>> spawn;
    uint64_t gen = 0;
    {
      std::lock_guard lock(mu_);
      StepLocked(dt, &spawn);
      gen = ctl_->program_gen;
    }
    for (auto& [host, port] : spawn)
      Spawn(std::thread([this, h = host, p = port, gen] { ReverseSession(h, p, gen); }));
  }
}

void UrSim::StepLocked(double dt, std::vector<std::pair<std::string, int>>* spawn) {
  Ctl& c = *ctl_;
  c.time_s += dt;
  if (c.mode_timer > 0) {
    c.mode_timer -= dt;
    if (c.mode_timer <= 0) c.robot_mode = c.mode_target;
  }
  const bool can_move = c.robot_mode == RobotMode::kRunning && c.safety_mode == SafetyMode::kNormal;
  if (!can_move && c.running) StopProgramLocked();
  if (!c.running) return;
  const double scale = config_.speed_scale;
  // Run statements until one takes time.
  while (!c.moving && c.sleep_left <= 0 && !c.external && c.pc < c.prog.size()) {
    const Stmt& s = c.prog[c.pc];
    switch (s.kind) {
      case Stmt::kWriteReg: c.out_int[s.reg] = s.value; break;
      case Stmt::kSleep: c.sleep_left = s.seconds; break;
      case Stmt::kStopJ: c.qd = {}; break;
      case Stmt::kExternal:
        c.external = true;
        c.ext_mode = 0;
        c.ext_target = c.q;
        spawn->emplace_back(s.host, s.port);
        break;
      case Stmt::kMoveJ:
      case Stmt::kMoveL: {
        c.moving = true;
        c.motion_kind = s.kind;
        c.t = 0;
        c.q0 = c.q;
        ++c.motions;
        if (s.kind == Stmt::kMoveJ) {
          c.q1 = s.v;
          double d = 0;
          for (int j = 0; j < 6; ++j) d = std::max(d, std::abs(c.q1[j] - c.q0[j]));
          c.profile.Init(d, s.vel * scale, s.a * scale * scale);
        } else {
          c.T0 = ForwardKinematics(c.q, config_.dh);
          c.T1 = script::IsometryFromPose(s.v);
          const double dp = (c.T1.translation() - c.T0.translation()).norm();
          const double dr = Eigen::AngleAxisd(c.T0.linear().transpose() * c.T1.linear()).angle();
          c.profile.Init(std::max(dp, 0.1 * dr), s.vel * scale, s.a * scale * scale);
        }
        break;
      }
      case Stmt::kNop: break;
    }
    ++c.pc;
  }
  if (c.sleep_left > 0) c.sleep_left -= dt * scale;
  if (c.moving) {
    c.t += dt;
    const double f = c.profile.Fraction(c.t);
    const Joints prev = c.q;
    if (c.motion_kind == Stmt::kMoveJ) {
      for (int j = 0; j < 6; ++j) c.q[j] = c.q0[j] + f * (c.q1[j] - c.q0[j]);
    } else {
      Isometry3 T = Isometry3::Identity();
      T.translation() = c.T0.translation() + f * (c.T1.translation() - c.T0.translation());
      T.linear() = Quat(c.T0.linear()).slerp(f, Quat(c.T1.linear())).toRotationMatrix();
      IkOptions ik;
      ik.dh = config_.dh;
      ik.min_sin_q3 = ik.min_sin_q5 = 1e-6;  // the controller follows the path through near-singular poses
      auto q = InverseKinematicsNearest(T, c.q, ik);
      if (!q) {
        c.last_error = "movel: inverse kinematics failed";
        StopProgramLocked();
        return;
      }
      c.q = *q;
    }
    for (int j = 0; j < 6; ++j) c.qd[j] = (c.q[j] - prev[j]) / dt;
    if (c.armed && c.motions == c.armed_motion && f >= c.armed_fraction) {
      c.armed = false;
      if (c.armed_fault == SimFault::kProtectiveStop) {
        ProtectiveStopLocked();
        return;
      }
      ++drop_gen_;  // the controller keeps moving; only the network goes away
    }
    if (c.t >= c.profile.duration) {
      c.moving = false;
      c.qd = {};
    }
  }
  if (c.external) {
    const double step = config_.servo_speed_rad_s * scale * dt;
    for (int j = 0; j < 6; ++j) {
      if (c.ext_mode == 1) {
        c.q[j] += std::clamp(c.ext_target[j] - c.q[j], -step, step);
      } else if (c.ext_mode == 2) {
        c.q[j] += std::clamp(c.ext_target[j], -config_.servo_speed_rad_s, config_.servo_speed_rad_s) * scale * dt;
      }
    }
  }
  if (!c.moving && !c.external && c.sleep_left <= 0 && c.pc >= c.prog.size() && !c.idle_program) {
    c.running = false;
    ++c.program_gen;
  }
}

// ------------------------------------------------------------------------- URScript

void UrSim::HandleSpecialLineLocked(const std::string& line) {
  Ctl& c = *ctl_;
  if (line == "power on") {
    if (c.robot_mode == RobotMode::kPowerOff) {
      c.robot_mode = RobotMode::kPowerOn;
      c.mode_target = RobotMode::kIdle;
      c.mode_timer = config_.power_on_delay_s;
    }
  } else if (line == "power off") {
    StopProgramLocked();
    c.robot_mode = c.mode_target = RobotMode::kPowerOff;
  } else if (line == "set robotmode run") {
    if (c.robot_mode == RobotMode::kIdle) {
      c.mode_target = RobotMode::kRunning;
      c.mode_timer = config_.brake_release_delay_s;
    }
  } else if (line == "set unlock protective stop") {
    const double since = std::chrono::duration<double>(Clock::now() - c.pstop_time).count();
    if (c.safety_mode == SafetyMode::kProtectiveStop && since >= config_.unlock_delay_s) c.safety_mode = SafetyMode::kNormal;
  } else if (line == "stop program") {
    StopProgramLocked();
  }
}

void UrSim::HandleScriptLocked(const std::string& name, const std::vector<std::string>& lines) {
  Ctl& c = *ctl_;
  ++c.programs_received;
  std::vector<Stmt> prog;
  for (const std::string& raw : lines) {
    const std::string l = Trim(raw);
    if (l.empty() || l[0] == '#') continue;
    Stmt s;
    if (l.rfind("movej(", 0) == 0 || l.rfind("movel(", 0) == 0) {
      s.kind = l[4] == 'j' ? Stmt::kMoveJ : Stmt::kMoveL;
      if (!ParseVector(l, &s.v)) {
        c.last_error = "RUNTIME_EXCEPTION: cannot parse '" + l + "'";
        return;
      }
      s.a = Keyword(l, "a=", s.kind == Stmt::kMoveJ ? 1.4 : 1.2);
      s.vel = Keyword(l, "v=", s.kind == Stmt::kMoveJ ? 1.05 : 0.25);
      if (!(s.a > 0 && s.vel > 0)) {
        c.last_error = "RUNTIME_EXCEPTION: bad speed in '" + l + "'";
        return;
      }
    } else if (l.rfind("write_output_integer_register(", 0) == 0) {
      s.kind = Stmt::kWriteReg;
      const char* p = l.c_str() + std::strlen("write_output_integer_register(");
      char* end = nullptr;
      s.reg = static_cast<int>(std::strtol(p, &end, 10));
      if (*end == ',') ++end;
      s.value = static_cast<int32_t>(std::strtol(end, nullptr, 10));
      if (s.reg < 0 || s.reg > 47) {
        c.last_error = "RUNTIME_EXCEPTION: register out of range in '" + l + "'";
        return;
      }
    } else if (l.rfind("stopj(", 0) == 0) {
      s.kind = Stmt::kStopJ;
    } else if (l.rfind("sleep(", 0) == 0) {
      s.kind = Stmt::kSleep;
      s.seconds = std::strtod(l.c_str() + 6, nullptr);
    } else if (l.rfind("socket_open(", 0) == 0 && l.find("reverse_socket") != std::string::npos) {
      s.kind = Stmt::kExternal;
      const size_t q1 = l.find('"'), q2 = l.find('"', q1 + 1);
      if (q1 == std::string::npos || q2 == std::string::npos) {
        c.last_error = "RUNTIME_EXCEPTION: bad socket_open";
        return;
      }
      s.host = l.substr(q1 + 1, q2 - q1 - 1);
      s.port = static_cast<int>(std::strtol(l.c_str() + q2 + 2, nullptr, 10));
      prog.push_back(s);
      break;  // the rest is the streaming loop, which ReverseSession implements
    } else if (l.rfind("set_tcp(", 0) == 0 || l.rfind("textmsg(", 0) == 0 || l == "sync()" ||
               l.find(" = ") != std::string::npos) {
      continue;  // no effect on the simulation
    } else {
      c.last_error = "RUNTIME_EXCEPTION: unknown statement '" + l + "'";
      return;
    }
    prog.push_back(s);
  }
  // §3.1: a new program replaces (stops) the running one.
  StopProgramLocked();
  if (c.robot_mode != RobotMode::kRunning || c.safety_mode != SafetyMode::kNormal) {
    c.last_error = "program not started: robot not running";
    return;
  }
  c.prog = std::move(prog);
  c.pc = 0;
  c.name = name;
  c.running = true;
  c.sleep_left = 0;
  c.last_error.clear();
}

void UrSim::SecondarySession(net::Socket s, uint64_t gen) {
  // VERSION first, then ROBOT_STATE at 10 Hz; scripts are read in between.
  if (!net::SendAll(s.fd(), primary::EncodeVersionMessage(0, "URControl", static_cast<uint8_t>(config_.major_version),
                                                          static_cast<uint8_t>(config_.minor_version), 4, 0),
                    Millis(1000)))
    return;
  std::string buffer;
  bool in_program = false;
  std::string name;
  std::vector<std::string> lines;
  auto next_state = Clock::now();
  while (!Dropped(gen)) {
    if (Clock::now() >= next_state) {
      next_state += Millis(100);
      std::string sub;
      {
        std::lock_guard lock(mu_);
        const Ctl& c = *ctl_;
        primary::RobotModeData d;
        d.timestamp = static_cast<uint64_t>(c.time_s * 1e6);
        d.real_robot_connected = true;
        d.real_robot_enabled = true;
        d.power_on = c.robot_mode >= RobotMode::kPowerOn && c.robot_mode != RobotMode::kBackdrive;
        d.protective_stopped = c.safety_mode == SafetyMode::kProtectiveStop;
        d.program_running = c.running;
        d.robot_mode = static_cast<int8_t>(c.robot_mode);
        sub = primary::EncodeRobotModeData(d, 47) + primary::EncodeJointData(c.q, c.q) +
              primary::EncodeCartesianInfo(script::PoseFromIsometry(ForwardKinematics(c.q, config_.dh)));
      }
      // An unknown sub-package type: clients must skip it by length.
      sub += std::string("\x00\x00\x00\x0A\x63\x01\x02\x03\x04\x05", 10);
      if (!net::SendAll(s.fd(), primary::EncodeRobotState(sub), Millis(1000))) return;
    }
    if (net::WaitReadable(s.fd(), Millis(20)) <= 0) continue;
    char chunk[4096];
    const ssize_t k = ::recv(s.fd(), chunk, sizeof chunk, MSG_DONTWAIT);
    if (k == 0) return;
    if (k < 0) continue;
    buffer.append(chunk, static_cast<size_t>(k));
    if (buffer.size() > (1u << 20)) return;  // runaway input
    size_t nl;
    while ((nl = buffer.find('\n')) != std::string::npos) {
      const std::string raw = buffer.substr(0, nl);
      buffer.erase(0, nl + 1);
      const std::string t = Trim(raw);
      if (!in_program) {
        if (t.rfind("def ", 0) == 0 || t.rfind("sec ", 0) == 0) {
          in_program = true;
          name = t.substr(4, t.find('(') == std::string::npos ? std::string::npos : t.find('(') - 4);
          lines.clear();
        } else if (!t.empty()) {
          std::lock_guard lock(mu_);
          HandleSpecialLineLocked(t);
        }
      } else if (raw == "end" || raw == "end\r") {
        in_program = false;
        std::lock_guard lock(mu_);
        HandleScriptLocked(name, lines);
      } else {
        lines.push_back(raw);
      }
    }
  }
}

void UrSim::ReverseSession(std::string host, int port, uint64_t program_gen) {
  // The robot side of External Control (§7.1): up to 5 connection attempts 0.2 s apart.
  const uint64_t net_gen = drop_gen_.load();
  net::Socket s;
  for (int attempt = 0; attempt < 5 && !stop_; ++attempt) {
    auto c = net::Connect(host, static_cast<uint16_t>(port), Millis(1000));
    if (c) {
      s = std::move(*c);
      break;
    }
    std::this_thread::sleep_for(Millis(200));
  }
  auto end_program = [&](const char* why, bool watchdog) {
    std::lock_guard lock(mu_);
    if (ctl_->program_gen == program_gen) {
      if (why) ctl_->last_error = why;
      if (watchdog) ++ctl_->watchdog_trips;
      StopProgramLocked();  // stopj(4.0) and halt
    }
    ctl_->external_connected = false;
  };
  if (!s.valid()) {
    end_program("socket_open: reverse socket connection failed", false);
    return;
  }
  {
    std::lock_guard lock(mu_);
    if (ctl_->program_gen == program_gen) ctl_->external_connected = true;
  }
  // The first read blocks (URScript timeout 0); bounded here so a silent PC cannot pin us.
  Millis timeout(10000);
  uint8_t msg[reverse::kMessageBytes];
  for (;;) {
    {
      std::lock_guard lock(mu_);
      if (ctl_->program_gen != program_gen) {  // replaced, stopped or protective stop
        ctl_->external_connected = false;
        return;
      }
    }
    if (stop_ || drop_gen_.load() != net_gen) {
      end_program("reverse socket dropped", false);
      return;
    }
    const auto deadline = Clock::now() + timeout;
    RobotStatus st = MakeRobotError(RobotErrorCode::kTimeout, "");
    // Read in short slices so a replaced program is noticed promptly.
    size_t got = 0;
    while (got < sizeof msg) {
      const auto left = std::chrono::duration_cast<Millis>(deadline - Clock::now());
      if (left.count() <= 0) break;
      const int r = net::WaitReadable(s.fd(), std::min(left, Millis(20)));
      if (r == 0) {
        std::lock_guard lock(mu_);
        if (ctl_->program_gen != program_gen) break;
        continue;
      }
      const ssize_t k = ::recv(s.fd(), msg + got, sizeof msg - got, MSG_DONTWAIT);
      if (k == 0) {
        end_program("reverse socket closed by the PC", false);
        return;
      }
      if (k > 0) got += static_cast<size_t>(k);
    }
    if (got < sizeof msg) {
      std::lock_guard lock(mu_);
      if (ctl_->program_gen != program_gen) {
        ctl_->external_connected = false;
        return;
      }
      // Watchdog: "Socket timed out waiting for command on reverse_socket" -> stopj + halt.
      ctl_->last_error = "reverse socket read timed out";
      ++ctl_->watchdog_trips;
      StopProgramLocked();
      ctl_->external_connected = false;
      return;
    }
    const reverse::Message m = reverse::DecodeMessage(msg);
    if (m.mode == reverse::ControlMode::kStopped) {
      end_program(nullptr, false);
      return;
    }
    {
      std::lock_guard lock(mu_);
      if (ctl_->program_gen == program_gen) {
        ctl_->ext_mode = static_cast<int>(m.mode);
        ctl_->ext_target = m.values;
      }
    }
    timeout = Millis(std::clamp(m.timeout_ms, 1, 10000));
  }
}

// ------------------------------------------------------------------------- Dashboard

std::string UrSim::DashboardReply(const std::string& line, bool* quit) {
  const std::string cmd = Lower(Trim(line));
  std::lock_guard lock(mu_);
  Ctl& c = *ctl_;
  const bool playing = c.running;
  if (cmd == "power on") {
    HandleSpecialLineLocked("power on");
    return "Powering on";
  }
  if (cmd == "power off") {
    HandleSpecialLineLocked("power off");
    return "Powering off";
  }
  if (cmd == "brake release") {
    HandleSpecialLineLocked("set robotmode run");
    return "Brake releasing";
  }
  if (cmd == "play") {
    if (c.robot_mode != RobotMode::kRunning || c.safety_mode != SafetyMode::kNormal || c.loaded.empty())
      return "Failed to execute: play";
    StopProgramLocked();
    c.prog.clear();
    c.pc = 0;
    c.running = true;
    c.idle_program = true;
    c.name = c.loaded;
    return "Starting program";
  }
  if (cmd == "stop") {
    StopProgramLocked();
    return "Stopped";
  }
  if (cmd == "pause") return playing ? "Pausing program" : "Failed to execute: pause";
  if (cmd.rfind("load ", 0) == 0) {
    c.loaded = Trim(line).substr(5);
    return "Loading program: " + c.loaded;
  }
  if (cmd == "robotmode") return std::string("Robotmode: ") + RobotModeName(c.robot_mode);
  if (cmd == "safetymode") return std::string("Safetymode: ") + SafetyModeName(c.safety_mode);
  if (cmd == "safetystatus") return std::string("Safetystatus: ") + SafetyModeName(c.safety_mode);
  if (cmd == "unlock protective stop") {
    const double since = std::chrono::duration<double>(Clock::now() - c.pstop_time).count();
    if (c.safety_mode == SafetyMode::kProtectiveStop && since < config_.unlock_delay_s)
      return "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of protective stop before unlocking";
    if (c.safety_mode == SafetyMode::kProtectiveStop) c.safety_mode = SafetyMode::kNormal;
    return "Protective stop releasing";
  }
  if (cmd == "close safety popup") return "closing safety popup";
  if (cmd == "close popup") return "closing popup";
  if (cmd == "restart safety") {
    StopProgramLocked();
    c.safety_mode = SafetyMode::kNormal;
    c.robot_mode = c.mode_target = RobotMode::kPowerOff;
    return "Restarting safety";
  }
  if (cmd == "running") return playing ? "Program running: true" : "Program running: false";
  if (cmd == "programstate") return (playing ? "PLAYING " : "STOPPED ") + (c.name.empty() ? c.loaded : c.name);
  if (cmd == "get loaded program") return c.loaded.empty() ? "No program loaded" : "Loaded program: " + c.loaded;
  if (cmd == "is in remote control") return "true";
  if (cmd == "polyscopeversion")
    return "URSoftware " + std::to_string(config_.major_version) + "." + std::to_string(config_.minor_version) + ".4.0 (Jan 01 2026)";
  if (cmd == "version") return std::to_string(config_.major_version) + "." + std::to_string(config_.minor_version) + ".4.0";
  if (cmd == "get robot model") return "UR5";
  if (cmd == "get serial number") return "20265500001";
  if (cmd == "quit") {
    *quit = true;
    return "Disconnected";
  }
  return "could not understand: '" + Trim(line) + "'";
}

void UrSim::DashboardSession(net::Socket s, uint64_t gen) {
  if (!net::SendAll(s.fd(), "Connected: Universal Robots Dashboard Server\n", Millis(1000))) return;
  net::LineReader reader;
  while (!Dropped(gen)) {
    auto line = reader.ReadLine(s.fd(), Millis(50));
    if (!line) {
      if (line.error().code == RobotErrorCode::kTimeout) continue;
      return;  // closed or over-long line
    }
    if (dashboard_stall_) continue;  // stalled server: the client must time out
    bool quit = false;
    const std::string reply = DashboardReply(*line, &quit);
    if (!net::SendAll(s.fd(), reply + "\n", Millis(1000)) || quit) return;
  }
}

// ------------------------------------------------------------------------------ RTDE

void UrSim::RtdeSession(net::Socket s, uint64_t gen, int id) {
  using rtde::Type;
  int version = 0;
  rtde::Recipe outputs;
  std::map<uint8_t, rtde::Recipe> inputs;
  uint8_t next_input_id = 1;
  double hz = 0;
  bool started = false;
  const double max_hz = config_.major_version < 5 ? 125.0 : 500.0;
  auto next_emit = Clock::now();
  auto release_claims = [&] {
    std::lock_guard lock(mu_);
    std::erase_if(ctl_->claims, [id](const auto& kv) { return kv.second == id; });
  };
  auto reply = [&](Type t, std::string_view payload) { return static_cast<bool>(net::SendAll(s.fd(), rtde::Encode(t, payload), Millis(1000))); };
  while (!Dropped(gen)) {
    // Emit U packages on schedule; handle requests in between.
    if (started && Clock::now() >= next_emit) {
      next_emit += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / hz));
      if (Clock::now() > next_emit + Millis(100)) next_emit = Clock::now();  // overloaded host: skip
      net::BeWriter w;
      if (version >= 2) w.U8(outputs.id);
      {
        std::lock_guard lock(mu_);
        const Ctl& c = *ctl_;
        for (size_t i = 0; i < outputs.names.size(); ++i) {
          const std::string& n = outputs.names[i];
          const rtde::ValueType t = outputs.types[i];
          std::array<double, 6> v6{};
          double d = 0;
          int64_t iv = 0;
          if (n == "timestamp") d = c.time_s;
          else if (n == "actual_q" || n == "target_q") v6 = c.q;
          else if (n == "actual_qd" || n == "target_qd") v6 = c.qd;
          else if (n == "actual_TCP_pose" || n == "target_TCP_pose") v6 = script::PoseFromIsometry(ForwardKinematics(c.q, config_.dh));
          else if (n == "robot_mode") iv = static_cast<int>(c.robot_mode);
          else if (n == "safety_mode" || n == "safety_status") iv = static_cast<int>(c.safety_mode);
          else if (n == "runtime_state") iv = c.running ? kPlaying : kStopped;
          else if (n == "robot_status_bits") iv = (c.robot_mode >= RobotMode::kPowerOn ? 1 : 0) | (c.running ? 2 : 0);
          else if (n == "safety_status_bits")
            iv = c.safety_mode == SafetyMode::kNormal ? 1 : (c.safety_mode == SafetyMode::kProtectiveStop ? 4 : 0);
          else if (n == "speed_scaling" || n == "target_speed_fraction") d = 1.0;
          else if (n.rfind("output_int_register_", 0) == 0) iv = c.out_int[std::atoi(n.c_str() + 20)];
          else if (n.rfind("output_double_register_", 0) == 0) d = c.out_double[std::atoi(n.c_str() + 23)];
          switch (t) {
            case rtde::ValueType::kBool:
            case rtde::ValueType::kUint8: w.U8(static_cast<uint8_t>(iv)); break;
            case rtde::ValueType::kUint32: w.U32(static_cast<uint32_t>(iv)); break;
            case rtde::ValueType::kInt32: w.I32(static_cast<int32_t>(iv)); break;
            case rtde::ValueType::kUint64: w.U64(static_cast<uint64_t>(iv)); break;
            case rtde::ValueType::kDouble: w.F64(d); break;
            case rtde::ValueType::kVector3d: for (int k = 0; k < 3; ++k) w.F64(v6[k]); break;
            case rtde::ValueType::kVector6d: for (double x : v6) w.F64(x); break;
            default: for (int k = 0; k < 6; ++k) w.I32(0); break;
          }
        }
      }
      // A client that stops reading fills the socket buffer: close it (RTDE Python #6).
      if (!net::SendAll(s.fd(), rtde::Encode(Type::kDataPackage, w.bytes()), Millis(config_.send_stall_close_ms))) break;
    }
    const auto wait = started ? std::max(Millis(0), std::chrono::duration_cast<Millis>(next_emit - Clock::now())) : Millis(50);
    const int r = net::WaitReadable(s.fd(), std::min(wait, Millis(50)));
    if (r == 0) continue;
    if (r < 0) break;
    uint8_t h[3];
    if (!net::RecvExact(s.fd(), h, 3, Millis(1000))) break;
    const size_t size = (h[0] << 8) | h[1];
    if (size < 3) break;  // malformed: drop the client
    std::string payload(size - 3, '\0');
    if (!net::RecvExact(s.fd(), payload.data(), payload.size(), Millis(1000))) break;  // truncated
    net::BeReader rd(payload);
    const auto type = static_cast<Type>(h[2]);
    bool ok = true;
    switch (type) {
      case Type::kRequestProtocolVersion: {
        const uint16_t v = rd.U16();
        const bool accept = rd.ok() && v >= 1 && v <= config_.max_protocol_version;
        if (accept) version = v;
        ok = reply(type, std::string(1, accept ? '\x01' : '\x00'));
        break;
      }
      case Type::kGetUrcontrolVersion: {
        net::BeWriter w;
        w.U32(static_cast<uint32_t>(config_.major_version));
        w.U32(static_cast<uint32_t>(config_.minor_version));
        w.U32(4);
        w.U32(0);
        ok = reply(type, w.bytes());
        break;
      }
      case Type::kSetupOutputs: {
        double f = max_hz;
        if (version >= 2) f = rd.F64();
        const std::vector<std::string> names = rtde::SplitNames(rd.Rest());
        std::string types;
        bool all_found = !names.empty();
        for (size_t i = 0; i < names.size(); ++i) {
          const rtde::ValueType t = rtde::VariableType(names[i], false);
          all_found &= t != rtde::ValueType::kNotFound;
          types += (i ? "," : "") + std::string(rtde::TypeName(t));
        }
        const bool freq_ok = rd.ok() && f > 0 && f <= max_hz;
        uint8_t rid = 0;
        if (all_found && freq_ok) {
          outputs = {};
          outputs.names = names;
          std::vector<std::string> tn = rtde::SplitNames(types);
          (void)outputs.SetTypes(tn);
          outputs.id = rid = 1;
          hz = f;
        }
        if (!freq_ok) types.clear();
        ok = reply(type, version >= 2 ? std::string(1, static_cast<char>(rid)) + types : types);
        break;
      }
      case Type::kSetupInputs: {
        const std::vector<std::string> names = rtde::SplitNames(rd.Rest());
        std::string types;
        bool usable = !names.empty();
        {
          std::lock_guard lock(mu_);
          for (size_t i = 0; i < names.size(); ++i) {
            rtde::ValueType t = rtde::VariableType(names[i], true);
            auto it = ctl_->claims.find(names[i]);
            if (t != rtde::ValueType::kNotFound && it != ctl_->claims.end() && it->second != id) t = rtde::ValueType::kInUse;
            usable &= t != rtde::ValueType::kNotFound && t != rtde::ValueType::kInUse;
            types += (i ? "," : "") + std::string(rtde::TypeName(t));
          }
          if (usable)
            for (const auto& n : names) ctl_->claims[n] = id;
        }
        uint8_t rid = 0;
        if (usable) {
          rtde::Recipe in;
          in.names = names;
          (void)in.SetTypes(rtde::SplitNames(types));
          in.id = rid = next_input_id++;
          inputs[rid] = in;
        }
        ok = reply(type, std::string(1, static_cast<char>(rid)) + types);
        break;
      }
      case Type::kStart:
        started = !outputs.names.empty();
        next_emit = Clock::now();
        ok = reply(type, std::string(1, started ? '\x01' : '\x00'));
        break;
      case Type::kPause:
        started = false;
        ok = reply(type, std::string(1, '\x01'));
        break;
      case Type::kDataPackage: {
        const uint8_t rid = rd.U8();
        auto it = inputs.find(rid);
        const std::string_view values = rd.Rest();
        if (it == inputs.end() || values.size() != it->second.payload_size) {
          ok = false;  // wrong recipe id or length: protocol violation, drop the client
          break;
        }
        std::lock_guard lock(mu_);
        for (size_t i = 0; i < it->second.names.size(); ++i) {
          const std::string& n = it->second.names[i];
          if (n.rfind("input_int_register_", 0) == 0)
            ctl_->in_int[std::atoi(n.c_str() + 19)] = static_cast<int32_t>(rtde::GetInt(it->second, values, static_cast<int>(i)));
          else if (n.rfind("input_double_register_", 0) == 0)
            ctl_->in_double[std::atoi(n.c_str() + 22)] = rtde::GetDouble(it->second, values, static_cast<int>(i));
        }
        break;
      }
      default: break;  // unknown types are ignored
    }
    if (!ok) break;
  }
  release_claims();
}

}  // namespace tongs::robot::ur
