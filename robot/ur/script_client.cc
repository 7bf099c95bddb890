#include "robot/ur/script_client.h"

#include <algorithm>

namespace tongs::robot::ur {

RobotStatus ScriptClient::Connect(const std::string& host, uint16_t port, Millis timeout) {
  Disconnect();
  auto s = net::Connect(host, port, timeout);
  if (!s) return s.error();
  socket_ = std::move(*s);
  {
    std::lock_guard lock(mu_);
    state_ = {};
    error_ = {};
  }
  stop_ = false;
  alive_ = true;
  reader_ = std::thread([this] { ReaderLoop(); });
  return {};
}

void ScriptClient::Disconnect() {
  stop_ = true;
  if (reader_.joinable()) reader_.join();
  alive_ = false;
  socket_.Close();
}

RobotStatus ScriptClient::Send(const std::string& script, Millis timeout) {
  if (!alive_) return MakeRobotError(RobotErrorCode::kConnection, "secondary interface not connected");
  std::lock_guard lock(send_mu_);
  return net::SendAll(socket_.fd(), script, timeout);
}

primary::State ScriptClient::state() const {
  std::lock_guard lock(mu_);
  return state_;
}

RobotError ScriptClient::last_error() const {
  std::lock_guard lock(mu_);
  return error_;
}

void ScriptClient::ReaderLoop() {
  constexpr uint32_t kMaxPackage = 1 << 20;
  RobotError err;
  while (!stop_) {
    const int r = net::WaitReadable(socket_.fd(), Millis(50));
    if (stop_) break;
    if (r == 0) continue;  // the stream is 10 Hz; silence alone is not an error here
    uint8_t len_bytes[4];
    if (auto st = net::RecvExact(socket_.fd(), len_bytes, 4, Millis(2000)); !st) {
      err = st.error();
      break;
    }
    const uint32_t len = (uint32_t{len_bytes[0]} << 24) | (uint32_t{len_bytes[1]} << 16) |
                         (uint32_t{len_bytes[2]} << 8) | len_bytes[3];
    if (len < 5 || len > kMaxPackage) {
      err = MakeRobotError(RobotErrorCode::kProtocol, "primary package length ", len);
      break;
    }
    std::string pkg(len, '\0');
    std::copy(len_bytes, len_bytes + 4, pkg.begin());
    if (auto st = net::RecvExact(socket_.fd(), pkg.data() + 4, len - 4, Millis(2000)); !st) {
      err = MakeRobotError(st.error().code, "truncated primary package: ", st.error().message);
      break;
    }
    std::lock_guard lock(mu_);
    if (auto st = primary::ParsePackage(pkg, state_); !st) {
      err = st.error();
      break;
    }
    if (state_.key_messages.size() > 64) state_.key_messages.erase(state_.key_messages.begin());
  }
  {
    std::lock_guard lock(mu_);
    error_ = err;
  }
  alive_ = false;
}

}  // namespace tongs::robot::ur
