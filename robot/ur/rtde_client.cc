#include "robot/ur/rtde_client.h"

#include <algorithm>
#include <chrono>

namespace tongs::robot::ur {
namespace {
using Clock = std::chrono::steady_clock;
Millis Left(Clock::time_point deadline) {
  return std::max(Millis(1), std::chrono::duration_cast<Millis>(deadline - Clock::now()));
}
}  // namespace

RobotResult<std::pair<rtde::Type, std::string>> RtdeClient::ReadPackage(Millis timeout) {
  uint8_t header[rtde::kHeaderSize];
  if (auto st = net::RecvExact(socket_.fd(), header, sizeof header, timeout); !st) return st.error();
  const size_t size = (header[0] << 8) | header[1];
  if (size < rtde::kHeaderSize)
    return MakeRobotError(RobotErrorCode::kProtocol, "RTDE package size ", size, " < header");
  std::string payload(size - rtde::kHeaderSize, '\0');
  // The rest of a package follows its header promptly; a stall here is a truncated package.
  if (auto st = net::RecvExact(socket_.fd(), payload.data(), payload.size(), Millis(config_.reply_timeout_ms)); !st)
    return MakeRobotError(st.error().code, "truncated RTDE package: ", st.error().message);
  return std::make_pair(static_cast<rtde::Type>(header[2]), std::move(payload));
}

RobotResult<std::string> RtdeClient::Request(const std::string& packet, rtde::Type reply, Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  if (auto st = net::SendAll(socket_.fd(), packet, timeout); !st) return st.error();
  for (;;) {
    auto p = ReadPackage(Left(deadline));
    if (!p) return p.error();
    if (p->first == reply) return std::move(p->second);
    // Text messages (and stray data packages) may arrive between a request and its reply.
    if (Clock::now() >= deadline)
      return MakeRobotError(RobotErrorCode::kTimeout, "RTDE: no '", static_cast<char>(reply), "' reply");
  }
}

RobotStatus RtdeClient::Handshake(Millis timeout) {
  const Millis t(config_.reply_timeout_ms);
  auto s = net::Connect(config_.host, static_cast<uint16_t>(config_.port), std::min(timeout, t));
  if (!s) return s.error();
  socket_ = std::move(*s);
  // 1. Protocol version: 2, falling back to 1 (§5.2).
  protocol_version_ = 0;
  for (uint16_t v = 2; v >= 1 && protocol_version_ == 0; --v) {
    auto r = Request(rtde::EncodeRequestProtocolVersion(v), rtde::Type::kRequestProtocolVersion, t);
    if (!r) return r.error();
    if (r->size() != 1) return MakeRobotError(RobotErrorCode::kProtocol, "RTDE 'V' reply of ", r->size(), " bytes");
    if ((*r)[0] == 1) protocol_version_ = v;
  }
  if (protocol_version_ == 0) return MakeRobotError(RobotErrorCode::kRefused, "RTDE: controller accepts neither protocol 2 nor 1");
  // 2. Controller version -> maximum frequency.
  auto v = Request(rtde::EncodeGetUrcontrolVersion(), rtde::Type::kGetUrcontrolVersion, t);
  if (!v) return v.error();
  net::BeReader vr(*v);
  for (auto& x : version_) x = vr.U32();
  if (!vr.ok()) return MakeRobotError(RobotErrorCode::kProtocol, "RTDE 'v' reply truncated (", v->size(), " bytes)");
  const double max_hz = version_[0] < 5 ? 125.0 : 500.0;
  frequency_hz_ = config_.frequency_hz == 0 ? max_hz : config_.frequency_hz;
  if (!(frequency_hz_ > 0 && frequency_hz_ <= max_hz))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, "RTDE frequency ", frequency_hz_, " Hz outside (0, ", max_hz,
                          "] for controller ", version_[0], ".", version_[1]);
  // 3. Output recipe.
  auto o = Request(rtde::EncodeSetupOutputs(frequency_hz_, config_.outputs, protocol_version_), rtde::Type::kSetupOutputs, t);
  if (!o) return o.error();
  output_ = {};
  output_.names = config_.outputs;
  std::string_view otypes = *o;
  if (protocol_version_ >= 2) {
    if (otypes.empty()) return MakeRobotError(RobotErrorCode::kProtocol, "RTDE 'O' reply empty");
    output_.id = static_cast<uint8_t>(otypes[0]);
    otypes.remove_prefix(1);
  }
  if (auto st = output_.SetTypes(rtde::SplitNames(otypes)); !st) return st;
  // 4. Input recipe (IN_USE reported by name).
  input_ = {};
  if (!config_.inputs.empty()) {
    auto in = Request(rtde::EncodeSetupInputs(config_.inputs), rtde::Type::kSetupInputs, t);
    if (!in) return in.error();
    if (in->empty()) return MakeRobotError(RobotErrorCode::kProtocol, "RTDE 'I' reply empty");
    input_.names = config_.inputs;
    input_.id = static_cast<uint8_t>((*in)[0]);
    if (auto st = input_.SetTypes(rtde::SplitNames(std::string_view(*in).substr(1))); !st) return st;
  }
  // 5. Start.
  auto st = Request(rtde::EncodeStart(), rtde::Type::kStart, t);
  if (!st) return st.error();
  if (st->size() != 1 || (*st)[0] != 1) return MakeRobotError(RobotErrorCode::kRefused, "RTDE start refused");
  return {};
}

RobotStatus RtdeClient::Connect(Millis timeout) {
  Disconnect();
  const auto deadline = Clock::now() + timeout;
  Millis backoff(config_.backoff_initial_ms);
  for (;;) {
    auto st = Handshake(Left(deadline));
    if (st) break;
    socket_.Close();
    // Configuration errors do not heal by retrying.
    if (st.error().code == RobotErrorCode::kInvalidArgument || Clock::now() + backoff >= deadline) return st;
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, Millis(config_.backoff_max_ms));
  }
  {
    std::lock_guard lock(mu_);
    error_ = {};
  }
  stop_ = false;
  alive_ = true;
  reader_ = std::thread([this] { ReaderLoop(); });
  return {};
}

void RtdeClient::ReaderLoop() {
  // Timeout: many periods of silence mean the stream is dead (the controller streams whether
  // or not we read, so silence is never normal).
  const Millis silence(std::max(1000, config_.reply_timeout_ms));
  RobotError err;
  auto last = Clock::now();
  while (!stop_) {
    const int r = net::WaitReadable(socket_.fd(), Millis(50));  // 50 ms slices: stop_ is seen
    if (stop_) break;
    if (r == 0) {
      if (Clock::now() - last > silence) {
        err = MakeRobotError(RobotErrorCode::kTimeout, "RTDE stream silent for ", silence.count(), " ms");
        break;
      }
      continue;
    }
    auto p = ReadPackage(silence);
    if (!p) {
      err = p.error();
      break;
    }
    last = Clock::now();
    if (p->first != rtde::Type::kDataPackage) continue;  // text messages, pause replies
    std::string_view payload = p->second;
    if (protocol_version_ >= 2) {
      if (payload.empty() || static_cast<uint8_t>(payload[0]) != output_.id) continue;
      payload.remove_prefix(1);
    }
    if (payload.size() != output_.payload_size) {
      err = MakeRobotError(RobotErrorCode::kProtocol, "RTDE data package of ", payload.size(), " bytes, recipe needs ",
                           output_.payload_size);
      break;
    }
    {
      std::lock_guard lock(mu_);
      latest_.values.assign(payload);
      ++latest_.sequence;
    }
    cv_.notify_all();
  }
  {
    std::lock_guard lock(mu_);
    error_ = stop_ ? MakeRobotError(RobotErrorCode::kConnection, "RTDE disconnected") : err;
  }
  alive_ = false;
  cv_.notify_all();
}

RobotError RtdeClient::last_error() const {
  std::lock_guard lock(mu_);
  return error_;
}

void RtdeClient::Disconnect() {
  if (reader_.joinable()) {
    {
      std::lock_guard lock(send_mu_);
      (void)net::SendAll(socket_.fd(), rtde::EncodePause(), Millis(100));
    }
    stop_ = true;
    reader_.join();
  }
  alive_ = false;
  socket_.Close();
}

RobotResult<RtdeSample> RtdeClient::WaitNewer(uint64_t after, Millis timeout) {
  std::unique_lock lock(mu_);
  const bool ok = cv_.wait_for(lock, timeout, [&] { return latest_.sequence > after || !alive_; });
  if (latest_.sequence > after) return latest_;
  if (!alive_) return error_.code == RobotErrorCode::kNone ? MakeRobotError(RobotErrorCode::kConnection, "RTDE not connected") : error_;
  (void)ok;
  return MakeRobotError(RobotErrorCode::kTimeout, "RTDE: no data package in ", timeout.count(), " ms");
}

RobotStatus RtdeClient::SendInputs(const std::vector<double>& values, Millis timeout) {
  if (!alive_) return MakeRobotError(RobotErrorCode::kConnection, "RTDE not connected");
  if (input_.names.empty()) return MakeRobotError(RobotErrorCode::kInvalidArgument, "no RTDE input recipe configured");
  auto packed = rtde::PackInputs(input_, values);
  if (!packed) return packed.error();
  std::lock_guard lock(send_mu_);
  return net::SendAll(socket_.fd(), rtde::EncodeData(input_.id, *packed), timeout);
}

}  // namespace tongs::robot::ur
