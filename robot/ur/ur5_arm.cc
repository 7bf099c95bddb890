#include "robot/ur/ur5_arm.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace tongs::robot::ur {
namespace {
using Clock = std::chrono::steady_clock;
Millis Left(Clock::time_point deadline) {
  return std::max(Millis(1), std::chrono::duration_cast<Millis>(deadline - Clock::now()));
}
// Output recipe field indices (Ur5RtdeOutputs order).
enum Field { kTimestamp, kActualQ, kTcpPose, kRobotMode, kSafetyMode, kRuntimeState, kStarted, kDone };
constexpr int64_t kRuntimePlaying = 2;

bool AllFinite(const double* v, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}
}  // namespace

std::vector<std::string> Ur5RtdeOutputs() {
  return {"timestamp", "actual_q", "actual_TCP_pose", "robot_mode", "safety_mode", "runtime_state",
          "output_int_register_" + std::to_string(script::kStartedRegister),
          "output_int_register_" + std::to_string(script::kDoneRegister)};
}

void Ur5Config::Validate(std::string_view prefix) const {
  TONGS_CHECK(!host.empty(), prefix, "host must not be empty");
  for (auto [name, p] : {std::pair{"dashboard_port", dashboard_port}, {"secondary_port", secondary_port}, {"rtde_port", rtde_port}})
    TONGS_CHECK(p > 0 && p < 65536, prefix, name, " must be in [1, 65535], got ", p);
  TONGS_CHECK(reverse_port >= 0 && reverse_port < 65536, prefix, "reverse_port must be in [0, 65535], got ", reverse_port);
  TONGS_CHECK(rtde_frequency_hz >= 0 && rtde_frequency_hz <= 500, prefix, "rtde_frequency_hz must be in [0, 500], got ", rtde_frequency_hz);
  TONGS_CHECK(keepalive_timeout_ms >= 2 && keepalive_timeout_ms <= 1000, prefix, "keepalive_timeout_ms must be in [2, 1000], got ", keepalive_timeout_ms);
  TONGS_CHECK(servo_lookahead_s >= 0.03 && servo_lookahead_s <= 0.2, prefix, "servo_lookahead_s must be in [0.03, 0.2], got ", servo_lookahead_s);
  TONGS_CHECK(servo_gain >= 100 && servo_gain <= 2000, prefix, "servo_gain must be in [100, 2000], got ", servo_gain);
  TONGS_CHECK(io_timeout_ms > 0, prefix, "io_timeout_ms must be > 0, got ", io_timeout_ms);
  TONGS_CHECK(move_start_timeout_ms > 0, prefix, "move_start_timeout_ms must be > 0, got ", move_start_timeout_ms);
  TONGS_CHECK(backoff_initial_ms > 0 && backoff_max_ms >= backoff_initial_ms, prefix,
              "backoff_initial_ms must be > 0 and <= backoff_max_ms, got ", backoff_initial_ms, ", ", backoff_max_ms);
}

void Ur5Config::SetPortsFromBase(int base) {
  dashboard_port = base - 1;
  secondary_port = base + 2;
  rtde_port = base + 4;
}

Ur5Arm::Ur5Arm(const Ur5Config& config) : config_(config) {
  config_.Validate("arm.");
  RtdeClientConfig rc;
  rc.host = config_.host;
  rc.port = config_.rtde_port;
  rc.frequency_hz = config_.rtde_frequency_hz;
  rc.outputs = Ur5RtdeOutputs();
  rc.inputs = {"input_int_register_24"};
  rc.reply_timeout_ms = config_.io_timeout_ms;
  rc.backoff_initial_ms = config_.backoff_initial_ms;
  rc.backoff_max_ms = config_.backoff_max_ms;
  rtde_ = std::make_unique<RtdeClient>(rc);
  // Move ids must not repeat a marker left in the registers by an earlier session.
  next_move_id_ = static_cast<uint32_t>(Clock::now().time_since_epoch().count() % 1000000) * 1000 + 1;
}

Ur5Arm::~Ur5Arm() { Disconnect(); }

RobotResult<ArmState> Ur5Arm::Decode(const RtdeSample& s) const {
  const rtde::Recipe& r = rtde_->output_recipe();
  ArmState a;
  a.timestamp_s = rtde::GetDouble(r, s.values, kTimestamp);
  a.q = rtde::GetVector6d(r, s.values, kActualQ);
  a.T_base_flange = script::IsometryFromPose(rtde::GetVector6d(r, s.values, kTcpPose));
  a.robot_mode = static_cast<RobotMode>(rtde::GetInt(r, s.values, kRobotMode));
  a.safety_mode = static_cast<SafetyMode>(rtde::GetInt(r, s.values, kSafetyMode));
  a.program_running = rtde::GetInt(r, s.values, kRuntimeState) == kRuntimePlaying;
  a.sequence = s.sequence;
  if (!AllFinite(a.q.data(), 6)) return MakeRobotError(RobotErrorCode::kProtocol, "RTDE actual_q not finite");
  return a;
}

RobotStatus Ur5Arm::EnsureChannels(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (!rtde_->connected())
    if (auto st = rtde_->Connect(Left(deadline)); !st) return st;
  Millis backoff(config_.backoff_initial_ms);
  while (!script_.connected()) {
    auto st = script_.Connect(config_.host, static_cast<uint16_t>(config_.secondary_port), std::min(Left(deadline), Millis(config_.io_timeout_ms)));
    if (st) break;
    if (Clock::now() + backoff >= deadline) return st;
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, Millis(config_.backoff_max_ms));
  }
  return {};
}

RobotStatus Ur5Arm::Connect(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  Millis backoff(config_.backoff_initial_ms);
  for (;;) {
    auto st = dashboard_.Connect(config_.host, static_cast<uint16_t>(config_.dashboard_port), std::min(Left(deadline), Millis(config_.io_timeout_ms)));
    if (st) break;
    if (Clock::now() + backoff >= deadline) return st;
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, Millis(config_.backoff_max_ms));
  }
  if (auto st = EnsureChannels(Left(deadline)); !st) return st;
  auto mode = dashboard_.GetRobotMode(Left(deadline));
  if (!mode) return mode.error();
  if (config_.power_on && (*mode == RobotMode::kPowerOff || *mode == RobotMode::kIdle || *mode == RobotMode::kPowerOn)) {
    if (*mode == RobotMode::kPowerOff)
      if (auto st = dashboard_.PowerOn(Left(deadline)); !st) return st;
    if (auto st = dashboard_.BrakeRelease(Left(deadline)); !st) return st;
  }
  // The state stream may lag the Dashboard by a few packages: wait (bounded) for it to agree.
  uint64_t seq = 0;
  for (;;) {
    auto s = rtde_->WaitNewer(seq, std::min(Left(deadline), Millis(config_.io_timeout_ms)));
    if (!s) return s.error();
    seq = s->sequence;
    auto a = Decode(*s);
    if (!a) return a.error();
    const RobotErrorCode e = SafetyModeError(a->safety_mode);
    if (a->robot_mode == RobotMode::kRunning && e == RobotErrorCode::kNone) return {};
    if (Clock::now() >= deadline) {
      if (e != RobotErrorCode::kNone) return MakeRobotError(e, "safety mode ", SafetyModeName(a->safety_mode));
      return MakeRobotError(RobotErrorCode::kNotReady, "robot mode ", RobotModeName(a->robot_mode), " (need RUNNING)");
    }
  }
}

void Ur5Arm::Disconnect() {
  if (streaming_) (void)StopStreaming(Millis(config_.io_timeout_ms));
  script_.Disconnect();
  rtde_->Disconnect();
  dashboard_.Disconnect();
}

bool Ur5Arm::Connected() const { return rtde_->connected() && script_.connected(); }

RobotResult<ArmState> Ur5Arm::State(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (!rtde_->connected())
    if (auto st = rtde_->Connect(Left(deadline)); !st) return st.error();
  auto s = rtde_->WaitNewer(0, Left(deadline));
  if (!s) return s.error();
  return Decode(*s);
}

RobotStatus Ur5Arm::SetInputRegister(int32_t value, Millis timeout) {
  return rtde_->SendInputs({static_cast<double>(value)}, timeout);
}

RobotStatus Ur5Arm::RunMotion(const std::string& program, uint32_t id, const char* what, Millis timeout) {
  std::lock_guard lock(motion_mu_);
  const auto deadline = Clock::now() + timeout;
  if (streaming_)
    return MakeRobotError(RobotErrorCode::kRefused, what, ": streaming is active (a program would replace External Control)");
  if (auto st = EnsureChannels(Left(deadline)); !st) return st;
  auto s0 = rtde_->WaitNewer(0, std::min(Left(deadline), Millis(config_.io_timeout_ms)));
  if (!s0) return s0.error();
  auto a0 = Decode(*s0);
  if (!a0) return a0.error();
  if (const auto e = SafetyModeError(a0->safety_mode); e != RobotErrorCode::kNone)
    return MakeRobotError(e, what, ": safety mode ", SafetyModeName(a0->safety_mode));
  if (a0->robot_mode != RobotMode::kRunning)
    return MakeRobotError(RobotErrorCode::kNotReady, what, ": robot mode ", RobotModeName(a0->robot_mode));
  if (auto st = script_.Send(program, std::min(Left(deadline), Millis(config_.io_timeout_ms))); !st)
    return MakeRobotError(st.error().code, what, ": sending program: ", st.error().message);
  const auto start_deadline = Clock::now() + Millis(config_.move_start_timeout_ms);
  // A program written into a connection the controller has just dropped is lost without an
  // error: if it has not started after a third of the start budget, reconnect and resend once.
  auto resend_at = Clock::now() + Millis(config_.move_start_timeout_ms / 3);
  bool resent = false;
  const rtde::Recipe& r = rtde_->output_recipe();
  uint64_t seq = s0->sequence;
  bool started = false;
  for (;;) {
    if (!started && !resent && Clock::now() >= resend_at) {
      resent = true;
      if (!script_.connected())
        (void)script_.Connect(config_.host, static_cast<uint16_t>(config_.secondary_port), std::min(Left(deadline), Millis(config_.io_timeout_ms)));
      (void)script_.Send(program, std::min(Left(deadline), Millis(config_.io_timeout_ms)));
    }
    auto s = rtde_->WaitNewer(seq, std::min(Left(deadline), Millis(200)));
    if (!s) {
      if (s.error().code == RobotErrorCode::kTimeout && Clock::now() < deadline) continue;
      if (s.error().code != RobotErrorCode::kTimeout)
        return MakeRobotError(RobotErrorCode::kConnection, what, ": state stream lost: ", s.error().message);
    } else {
      seq = s->sequence;
      auto a = Decode(*s);
      if (!a) return a.error();
      if (rtde::GetInt(r, s->values, kDone) == id) return {};
      if (const auto e = SafetyModeError(a->safety_mode); e != RobotErrorCode::kNone)
        return MakeRobotError(e, what, " interrupted: safety mode ", SafetyModeName(a->safety_mode));
      if (rtde::GetInt(r, s->values, kStarted) == id) started = true;
      if (started && !a->program_running)
        return MakeRobotError(RobotErrorCode::kAborted, what, ": program stopped before the motion completed");
      if (!started && Clock::now() > start_deadline) {
        (void)Stop(Millis(config_.io_timeout_ms));
        return MakeRobotError(RobotErrorCode::kTimeout, what, ": program did not start within ", config_.move_start_timeout_ms, " ms");
      }
    }
    if (Clock::now() >= deadline) {
      (void)Stop(Millis(config_.io_timeout_ms));
      return MakeRobotError(RobotErrorCode::kTimeout, what, ": not finished after ", timeout.count(), " ms (arm stopped)");
    }
  }
}

RobotStatus Ur5Arm::MoveJ(const Joints& q, const MotionLimits& limits, Millis timeout) {
  if (auto st = CheckMotionLimits(limits); !st) return st;
  if (!AllFinite(q.data(), 6)) return MakeRobotError(RobotErrorCode::kInvalidArgument, "moveJ: target joints not finite");
  const uint32_t id = next_move_id_++;
  return RunMotion(script::MoveJProgram(id, q, limits.joint_accel_rad_s2, limits.joint_speed_rad_s), id, "moveJ", timeout);
}

RobotStatus Ur5Arm::MoveL(const Isometry3& T, const MotionLimits& limits, Millis timeout) {
  if (auto st = CheckMotionLimits(limits); !st) return st;
  if (!T.matrix().allFinite()) return MakeRobotError(RobotErrorCode::kInvalidArgument, "moveL: target pose not finite");
  const uint32_t id = next_move_id_++;
  return RunMotion(script::MoveLProgram(id, script::PoseFromIsometry(T), limits.tool_accel_m_s2, limits.tool_speed_m_s), id,
                   "moveL", timeout);
}

RobotStatus Ur5Arm::Stop(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (streaming_) (void)StopStreaming(Left(deadline));
  // Preferred: a program that decelerates (replaces whatever runs). Fallback: Dashboard stop.
  bool sent = false;
  if (!script_.connected())
    (void)script_.Connect(config_.host, static_cast<uint16_t>(config_.secondary_port), std::min(Left(deadline), Millis(config_.io_timeout_ms)));
  if (script_.connected()) sent = static_cast<bool>(script_.Send(script::StopProgram(4.0), Left(deadline)));
  if (!sent) {
    if (!dashboard_.connected())
      (void)dashboard_.Connect(config_.host, static_cast<uint16_t>(config_.dashboard_port), Left(deadline));
    auto st = dashboard_.Stop(Left(deadline));
    if (!st) return MakeRobotError(RobotErrorCode::kConnection, "stop: neither the secondary interface nor the Dashboard answered: ", st.error().message);
    sent = true;
  }
  // Confirm over RTDE when it is up: no program running, in a package that arrived after the
  // stop was sent. The cached package may predate it (after a reconnect it is the last one of the
  // dropped stream): a moveL sent just before a drop then looked "not running" yet, Stop returned
  // success, and the motion ran afterwards (fault campaign, seed 1, episodes 347 and 2381).
  if (!rtde_->connected()) (void)rtde_->Connect(Left(deadline));
  uint64_t seq = 0;
  if (auto cached = rtde_->WaitNewer(0, Millis(0))) seq = cached->sequence;
  auto resend_at = Clock::now() + Millis(1000);
  while (rtde_->connected() && Clock::now() < deadline) {
    auto s = rtde_->WaitNewer(seq, std::min(Left(deadline), Millis(200)));
    if (!s) continue;
    seq = s->sequence;
    auto a = Decode(*s);
    if (a && !a->program_running) return {};
    if (Clock::now() >= resend_at) {  // the stop may have gone into a dropped connection
      resend_at = Clock::now() + Millis(1000);
      if (!script_.connected())
        (void)script_.Connect(config_.host, static_cast<uint16_t>(config_.secondary_port), std::min(Left(deadline), Millis(config_.io_timeout_ms)));
      if (!script_.Send(script::StopProgram(4.0), Left(deadline))) {
        if (!dashboard_.connected())
          (void)dashboard_.Connect(config_.host, static_cast<uint16_t>(config_.dashboard_port), Left(deadline));
        (void)dashboard_.Stop(Left(deadline));
      }
    }
  }
  return rtde_->connected() ? MakeRobotError(RobotErrorCode::kTimeout, "stop: program still running after ", timeout.count(), " ms")
                            : RobotStatus{};  // sent; no state stream to confirm with
}

RobotStatus Ur5Arm::RecoverProtectiveStop(Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (!dashboard_.connected())
    if (auto st = dashboard_.Connect(config_.host, static_cast<uint16_t>(config_.dashboard_port), Left(deadline)); !st) return st;
  auto m = dashboard_.GetSafetyMode(Left(deadline));
  if (!m) return m.error();
  if (*m == SafetyMode::kProtectiveStop || *m == SafetyMode::kSafeguardStop) {
    if (auto st = dashboard_.UnlockProtectiveStop(Left(deadline)); !st) return st;
  } else if (const auto e = SafetyModeError(*m); e != RobotErrorCode::kNone) {
    return MakeRobotError(e, "recovery: safety mode ", SafetyModeName(*m), " needs manual recovery");
  }
  // Wait until the state stream agrees.
  uint64_t seq = 0;
  for (;;) {
    auto s = State(Left(deadline));
    if (s && s->sequence != seq && s->safety_mode == SafetyMode::kNormal) return {};
    if (s) seq = s->sequence;
    if (Clock::now() >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, "recovery: safety mode not NORMAL after unlock");
    std::this_thread::sleep_for(Millis(20));
  }
}

// ------------------------------------------------------------------------------- streaming

RobotStatus Ur5Arm::StartStreaming(StreamMode mode, Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (streaming_) return MakeRobotError(RobotErrorCode::kRefused, "streaming already active");
  std::lock_guard lock(motion_mu_);
  if (auto st = EnsureChannels(Left(deadline)); !st) return st;
  auto s = State(Left(deadline));
  if (!s) return s.error();
  if (const auto e = SafetyModeError(s->safety_mode); e != RobotErrorCode::kNone)
    return MakeRobotError(e, "streaming: safety mode ", SafetyModeName(s->safety_mode));
  reverse_listener_.Close();
  if (auto st = reverse_listener_.Listen(config_.pc_host, static_cast<uint16_t>(config_.reverse_port), 1); !st) return st;
  const double step_s = 1.0 / rtde_->frequency_hz();
  const std::string program = reverse::ExternalControlScript(config_.pc_host, reverse_listener_.port(), step_s,
                                                             config_.servo_lookahead_s, config_.servo_gain);
  if (auto st = script_.Send(program, Left(deadline)); !st) return st;
  auto c = reverse_listener_.Accept(Left(deadline));
  if (!c) {
    reverse_listener_.Close();
    return MakeRobotError(c.error().code, "streaming: robot did not connect to the reverse socket: ", c.error().message);
  }
  reverse_socket_ = std::move(*c);
  {
    std::lock_guard slock(stream_mu_);
    stream_mode_ = mode;
    stream_target_ = mode == StreamMode::kServoJ ? s->q : Joints{};
  }
  stream_stop_ = false;
  stream_failed_ = false;
  streaming_ = true;
  // The period is fixed here: a later RTDE reconnect must not change it under the thread.
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(step_s));
  stream_thread_ = std::thread([this, period] { StreamLoop(period); });
  return {};
}

void Ur5Arm::StreamLoop(std::chrono::steady_clock::duration period) {
  // One message per control cycle on a steady clock (§15: dedicated thread, steady pacing).
  auto next = Clock::now();
  const Millis budget(config_.keepalive_timeout_ms);
  while (!stream_stop_) {
    reverse::Message m;
    m.timeout_ms = config_.keepalive_timeout_ms;
    {
      std::lock_guard lock(stream_mu_);
      m.values = stream_target_;
      m.mode = stream_mode_ == StreamMode::kServoJ ? reverse::ControlMode::kServoJ : reverse::ControlMode::kSpeedJ;
    }
    if (!net::SendAll(reverse_socket_.fd(), reverse::EncodeMessage(m), budget)) {
      stream_failed_ = true;
      return;
    }
    next += period;
    const auto now = Clock::now();
    if (next < now) next = now;  // missed cycles are skipped, not bunched (non-RT PC)
    std::this_thread::sleep_until(next);
  }
  reverse::Message stop;
  stop.mode = reverse::ControlMode::kStopped;
  (void)net::SendAll(reverse_socket_.fd(), reverse::EncodeMessage(stop), budget);
}

RobotStatus Ur5Arm::StreamTarget(const Joints& target) {
  if (!streaming_) return MakeRobotError(RobotErrorCode::kNotReady, "streaming not started");
  if (stream_failed_) return MakeRobotError(RobotErrorCode::kConnection, "reverse socket lost (robot watchdog stops the arm)");
  if (!AllFinite(target.data(), 6)) return MakeRobotError(RobotErrorCode::kInvalidArgument, "stream target not finite");
  std::lock_guard lock(stream_mu_);
  stream_target_ = target;
  return {};
}

RobotStatus Ur5Arm::StopStreaming(Millis timeout) {
  if (!streaming_) return {};
  const bool failed = stream_failed_;
  stream_stop_ = true;
  if (stream_thread_.joinable()) stream_thread_.join();
  // Give the robot a moment to read the STOPPED message before the socket closes.
  (void)net::WaitReadable(reverse_socket_.fd(), std::min(timeout, Millis(500)));
  reverse_socket_.Close();
  reverse_listener_.Close();
  streaming_ = false;
  if (failed) return MakeRobotError(RobotErrorCode::kConnection, "reverse socket had failed during streaming");
  return {};
}

}  // namespace tongs::robot::ur
