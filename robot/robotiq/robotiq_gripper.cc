#include "robot/robotiq/robotiq_gripper.h"

#include <modbus.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <thread>

namespace tongs::robot::robotiq {
namespace {
using Clock = std::chrono::steady_clock;

uint8_t ToByte(double fraction) {
  return static_cast<uint8_t>(std::lround(std::clamp(fraction, 0.0, 1.0) * 255.0));
}
const char* ModelName(Model m) { return m == Model::k3Finger ? "Robotiq 3F" : "Robotiq 2F"; }
}  // namespace

struct RobotiqGripper::Modbus {
  modbus_t* ctx = nullptr;
  bool connected = false;
  ~Modbus() {
    if (ctx) {
      modbus_close(ctx);
      modbus_free(ctx);
    }
  }
};

void RobotiqConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(!host.empty(), prefix, "host must not be empty");
  TONGS_CHECK(port > 0 && port < 65536, prefix, "port must be in [1, 65535], got ", port);
  TONGS_CHECK(unit_id >= 0 && unit_id <= 247, prefix, "unit_id must be in [0, 247], got ", unit_id);
  TONGS_CHECK(output_address >= 0 && output_address <= 65535 - 8, prefix, "output_address out of range: ", output_address);
  TONGS_CHECK(input_address >= 0 && input_address <= 65535 - 8, prefix, "input_address out of range: ", input_address);
  TONGS_CHECK(poll_interval_ms >= 10 && poll_interval_ms <= 1000, prefix,
              "poll_interval_ms must be in [10, 1000] (registers update at 100 Hz), got ", poll_interval_ms);
  TONGS_CHECK(response_timeout_ms >= 10 && response_timeout_ms <= 60000, prefix,
              "response_timeout_ms must be in [10, 60000], got ", response_timeout_ms);
}

RobotiqGripper::RobotiqGripper(const RobotiqConfig& config) : config_(config), mb_(std::make_unique<Modbus>()) {
  config_.Validate("gripper.");
}

RobotiqGripper::~RobotiqGripper() { Disconnect(); }

RobotError RobotiqGripper::IoFailureLocked(const char* what) {
  const int err = errno;
  // Any I/O failure drops the link: a late reply must never be read as the next answer.
  if (mb_->ctx) modbus_close(mb_->ctx);
  mb_->connected = false;
  const RobotErrorCode code = (err == ETIMEDOUT || err == EAGAIN) ? RobotErrorCode::kTimeout
                              : (err >= MODBUS_ENOBASE) ? RobotErrorCode::kProtocol
                                                        : RobotErrorCode::kConnection;
  return MakeRobotError(code, ModelName(config_.model), " ", what, ": ", modbus_strerror(err));
}

RobotStatus RobotiqGripper::ConnectLocked() {
  if (mb_->connected) return {};
  if (!mb_->ctx) {
    mb_->ctx = modbus_new_tcp(config_.host.c_str(), config_.port);
    if (!mb_->ctx) return MakeRobotError(RobotErrorCode::kInvalidArgument, "modbus_new_tcp(", config_.host, "): ", modbus_strerror(errno));
    modbus_set_slave(mb_->ctx, config_.unit_id);
    const uint32_t ms = static_cast<uint32_t>(config_.response_timeout_ms);
    modbus_set_response_timeout(mb_->ctx, ms / 1000, (ms % 1000) * 1000);
  }
  if (modbus_connect(mb_->ctx) != 0) {
    const int err = errno;
    return MakeRobotError(RobotErrorCode::kConnection, ModelName(config_.model), " connect ", config_.host, ":",
                          config_.port, ": ", modbus_strerror(err));
  }
  mb_->connected = true;
  return {};
}

RobotStatus RobotiqGripper::Connect(Millis timeout) {
  // Reconnect with backoff (50 ms doubling to 1 s) until the timeout.
  const auto deadline = Clock::now() + timeout;
  Millis backoff(50);
  for (;;) {
    {
      std::lock_guard lock(mu_);
      auto st = ConnectLocked();
      if (st) return st;
      if (Clock::now() + backoff >= deadline) return st;
    }
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, Millis(1000));
  }
}

void RobotiqGripper::Disconnect() {
  std::lock_guard lock(mu_);
  if (mb_->ctx) modbus_close(mb_->ctx);
  mb_->connected = false;
}

RobotStatus RobotiqGripper::WriteLocked(const Request& r) {
  if (auto st = ConnectLocked(); !st) return st;
  const Registers8 regs = PackRegisters(EncodeRequest(config_.model, r));
  // Bytes 0..5 (action, options, reserved, position, speed, force) = 3 registers, as in the
  // manual's examples; individual finger control is not used.
  if (modbus_write_registers(mb_->ctx, config_.output_address, 3, regs.data()) != 3)
    return IoFailureLocked("write request (FC16)");
  last_ = r;
  return {};
}

RobotResult<robotiq::Status> RobotiqGripper::ReadLocked() {
  if (auto st = ConnectLocked(); !st) return st.error();
  Registers8 regs{};
  if (modbus_read_input_registers(mb_->ctx, config_.input_address, 8, regs.data()) != 8)
    return IoFailureLocked("read status (FC04)");
  return DecodeStatus(config_.model, UnpackRegisters(regs));
}

RobotResult<robotiq::Status> RobotiqGripper::RawStatus() {
  std::lock_guard lock(mu_);
  return ReadLocked();
}

GripperStatus RobotiqGripper::ToGripperStatus(const robotiq::Status& s) const {
  GripperStatus g;
  g.activated = s.activated();
  g.moving = s.gto && s.sta == 0;
  g.position = s.position / 255.0;
  g.requested = s.position_echo / 255.0;
  g.fault = s.fault;
  if (config_.model == Model::k3Finger) {
    // Pinch uses fingers A, B, C; any finger stopped by contact means an object.
    bool closing = false, opening = false, all_at = true, moving = false;
    for (int f = 0; f < 3; ++f) {
      closing |= s.detect[f] == 2;
      opening |= s.detect[f] == 1;
      all_at &= s.detect[f] == 3;
      moving |= s.detect[f] == 0;
    }
    g.object = closing ? ObjectStatus::kContactClosing
               : opening ? ObjectStatus::kContactOpening
               : (all_at && !moving) ? ObjectStatus::kAtRequest
                                     : ObjectStatus::kMoving;
  } else {
    g.object = static_cast<ObjectStatus>(s.detect[0]);
  }
  return g;
}

RobotStatus RobotiqGripper::Activate(Millis timeout) {
  std::lock_guard lock(mu_);
  const auto deadline = Clock::now() + timeout;
  const auto poll = Millis(config_.poll_interval_ms);
  // 1. Reset: rACT = 0 clears faults (also required after 0x0F), wait for gACT = 0 / gIMC = 0.
  if (auto st = WriteLocked(Request{}); !st) return st;
  for (;;) {
    auto s = ReadLocked();
    if (!s) return s.error();
    if (!s->act && s->imc == 0) break;
    if (Clock::now() >= deadline) return MakeRobotError(RobotErrorCode::kTimeout, ModelName(config_.model), " reset did not complete");
    std::this_thread::sleep_for(poll);
  }
  // 2. rACT = 1 with the desired mode; 3. poll until gIMC == 3 (activation + mode change done).
  Request r;
  r.act = true;
  r.mode = config_.mode;
  if (auto st = WriteLocked(r); !st) return st;
  for (;;) {
    std::this_thread::sleep_for(poll);
    auto s = ReadLocked();
    if (!s) return s.error();
    if (s->fault != 0 && !IsPriorityFault(config_.model, s->fault)) return FaultError(config_.model, s->fault);
    if (s->activated()) return {};
    if (Clock::now() >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, ModelName(config_.model), " activation not complete after ",
                            timeout.count(), " ms (gIMC ", int(s->imc), ")");
  }
}

RobotResult<GripperStatus> RobotiqGripper::Move(const GripCommand& cmd, Millis timeout) {
  for (double v : {cmd.position, cmd.speed, cmd.force})
    if (!(v >= 0.0 && v <= 1.0))
      return MakeRobotError(RobotErrorCode::kInvalidArgument, "gripper command fractions must be in [0, 1], got ", v);
  std::lock_guard lock(mu_);
  const auto deadline = Clock::now() + timeout;
  const auto poll = Millis(config_.poll_interval_ms);
  auto s0 = ReadLocked();
  if (!s0) return s0.error();
  if (s0->fault != 0 && !IsPriorityFault(config_.model, s0->fault)) return FaultError(config_.model, s0->fault);
  if (!s0->activated())
    return MakeRobotError(RobotErrorCode::kNotReady, ModelName(config_.model), " not activated (gACT ", int(s0->act),
                          ", gIMC ", int(s0->imc), ")");
  Request r;
  r.act = true;
  r.mode = config_.mode;
  r.position = ToByte(cmd.position);
  r.speed = ToByte(cmd.speed);
  r.force = ToByte(cmd.force);
  // §9.6 step 7: re-issuing a position after a contact needs an rGTO 0 -> 1 edge.
  if (last_.gto) {
    Request clear = r;
    clear.gto = false;
    clear.position = last_.position;
    if (auto st = WriteLocked(clear); !st) return st.error();
    // Wait until the status shows gGTO = 0: otherwise a stale "at target" from the previous
    // move to the same position could be taken as this move's result.
    for (;;) {
      std::this_thread::sleep_for(poll);
      auto s = ReadLocked();
      if (!s) return s.error();
      if (!s->gto) break;
      if (Clock::now() >= deadline)
        return MakeRobotError(RobotErrorCode::kTimeout, ModelName(config_.model), " did not acknowledge rGTO = 0");
    }
  }
  r.gto = true;
  if (auto st = WriteLocked(r); !st) return st.error();
  // §9.6 step 5: wait for the position-request echo, then for the fingers to stop.
  for (;;) {
    std::this_thread::sleep_for(poll);
    auto s = ReadLocked();
    if (!s) return s.error();
    if (s->fault != 0 && !IsPriorityFault(config_.model, s->fault)) return FaultError(config_.model, s->fault);
    if (s->position_echo == r.position && s->gto && s->sta != 0) return ToGripperStatus(*s);
    if (Clock::now() >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, ModelName(config_.model), " move to ", int(r.position),
                            " not finished after ", timeout.count(), " ms (position ", int(s->position), ")");
  }
}

RobotResult<GripperStatus> RobotiqGripper::Status(Millis timeout) {
  std::lock_guard lock(mu_);
  auto s = ReadLocked();
  if (!s) return s.error();
  if (s->fault != 0 && !IsPriorityFault(config_.model, s->fault)) return FaultError(config_.model, s->fault);
  return ToGripperStatus(*s);
}

RobotStatus RobotiqGripper::Halt(Millis timeout) {
  std::lock_guard lock(mu_);
  // rGTO = 0 stops the fingers where they are; rACT stays 1, so a held part stays held.
  if (!last_.act) return {};  // never activated by us: writing rACT = 1 would start activation
  Request r = last_;
  r.gto = false;
  return WriteLocked(r);
}

}  // namespace tongs::robot::robotiq
