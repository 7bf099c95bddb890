// Robot peers. The bytes are what a controller or gripper sends. RTDE, Dashboard and Modbus
// replies are parsed inside the client classes (and libmodbus), so a loopback peer on 127.0.0.1
// plays the bytes to the real client: the peer accepts one connection, sends every byte, closes
// its sending side and drains what the client writes until the client hangs up. The client's
// requests and the peer's bytes need no lock-step: replies are read in order from the stream.
// The primary/secondary stream is framed exactly as ScriptClient::ReaderLoop frames it and each
// package goes to primary::ParsePackage, the function the reader thread calls.
#include <sys/socket.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <string>
#include <thread>

#include "fuzz/check_common.h"
#include "robot/net.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/ur/dashboard_client.h"
#include "robot/ur/rtde_client.h"
#include "robot/ur/ur5_arm.h"
#include "robot/ur/ur_protocol.h"

namespace tongs::fuzz {
namespace {

using robot::Millis;
namespace net = robot::net;

class LoopbackPeer {
 public:
  LoopbackPeer(std::string_view target, const uint8_t* data, size_t size)
      : bytes_(reinterpret_cast<const char*>(data), size) {
    if (auto st = listener_.Listen("127.0.0.1", 0); !st) Finding(target, "loopback listen failed: " + st.error().message);
    port_ = listener_.port();
    thread_ = std::thread([this] { Serve(); });
  }
  ~LoopbackPeer() {
    done_ = true;
    thread_.join();
  }
  uint16_t port() const { return port_; }

 private:
  void Serve() {
    net::Socket s;
    while (!done_) {
      auto a = listener_.Accept(Millis(10));
      if (a) {
        s = std::move(*a);
        break;
      }
    }
    listener_.Close();  // a reconnect by the client is refused at once, never left pending
    if (!s.valid()) return;
    // Abortive close (RST): thousands of connections a second leave no TIME_WAIT behind.
    const linger lg{1, 0};
    ::setsockopt(s.fd(), SOL_SOCKET, SO_LINGER, &lg, sizeof lg);
    (void)net::SendAll(s.fd(), bytes_, Millis(2000));
    ::shutdown(s.fd(), SHUT_WR);
    char sink[4096];
    while (!done_) {
      const int r = net::WaitReadable(s.fd(), Millis(10));
      if (r < 0) break;
      if (r == 0) continue;
      if (::recv(s.fd(), sink, sizeof sink, 0) <= 0) break;
    }
  }

  std::string bytes_;
  net::Listener listener_;
  uint16_t port_ = 0;
  std::atomic<bool> done_{false};
  std::thread thread_;
};

// A robot client never reports failure with an empty message or a kNone code.
bool CheckError(std::string_view target, const robot::RobotError& e) {
  if (e.code == robot::RobotErrorCode::kNone) Finding(target, "failure reported with code kNone: " + e.message);
  if (e.message.empty()) Finding(target, "failure reported without a message");
  if (std::getenv("TONGS_FUZZ_VERBOSE")) std::fprintf(stderr, "%.*s: rejected: %s\n", static_cast<int>(target.size()),
                                                      target.data(), e.ToString().c_str());
  return false;
}

}  // namespace

bool FuzzRtde(const uint8_t* data, size_t size) {
  LoopbackPeer peer("rtde", data, size);
  // The recipes Ur5Arm negotiates (robot/ur/ur5_arm.cc).
  robot::ur::RtdeClientConfig c;
  c.port = peer.port();
  c.outputs = robot::ur::Ur5RtdeOutputs();
  c.inputs = {"input_int_register_24"};
  // Generous timeouts cost nothing (the peer hangs up after its bytes, so no read waits for
  // them) and keep a loaded machine from turning a valid stream into a timeout.
  c.reply_timeout_ms = 2000;
  c.backoff_initial_ms = 5000;  // > the connect budget: one handshake per input, no retry sleep
  c.backoff_max_ms = 5000;
  robot::ur::RtdeClient client(c);
  auto st = client.Connect(Millis(2000));
  if (!st) return CheckError("rtde", st.error());
  // Handshake accepted: the recipe must be consistent before any package is read with it.
  const auto& r = client.output_recipe();
  if (r.types.size() != c.outputs.size() || r.offsets.size() != c.outputs.size())
    Finding("rtde", "output recipe has " + std::to_string(r.types.size()) + " types for " +
                        std::to_string(c.outputs.size()) + " names");
  size_t end = 0;
  for (size_t i = 0; i < r.types.size(); ++i) {
    const size_t sz = robot::ur::rtde::ValueSize(r.types[i]);
    if (sz == 0) Finding("rtde", "accepted a NOT_FOUND / IN_USE output type");
    if (r.offsets[i] != end) Finding("rtde", "output offsets are not contiguous");
    end += sz;
  }
  if (end != r.payload_size) Finding("rtde", "payload_size disagrees with the types");
  if (!(client.frequency_hz() > 0 && client.frequency_hz() <= 500)) Finding("rtde", "frequency out of (0, 500]");
  auto sample = client.WaitNewer(0, Millis(2000));
  bool accepted = true;
  if (!sample) {
    accepted = CheckError("rtde", sample.error());
  } else {
    if (sample->values.size() != r.payload_size) Finding("rtde", "sample size differs from the recipe");
    // What Ur5Arm::Decode reads from every package.
    (void)robot::ur::rtde::GetDouble(r, sample->values, 0);
    for (int i = 0; i < static_cast<int>(r.types.size()); ++i) {
      (void)robot::ur::rtde::GetInt(r, sample->values, i);
      (void)robot::ur::rtde::GetDouble(r, sample->values, i);
      (void)robot::ur::rtde::GetVector6d(r, sample->values, i);
    }
  }
  if (!client.input_recipe().names.empty()) {
    // May find the stream already ended (the reader saw the peer hang up): an error, not a finding.
    auto in = client.SendInputs({7.0}, Millis(2000));
    if (!in) (void)CheckError("rtde", in.error());
  }
  client.Disconnect();
  return accepted;
}

bool FuzzDashboard(const uint8_t* data, size_t size) {
  LoopbackPeer peer("dashboard", data, size);
  robot::ur::DashboardClient d;
  const Millis t(2000);  // never reached: the peer hangs up after its bytes
  auto st = d.Connect("127.0.0.1", peer.port(), t);
  if (!st) return CheckError("dashboard", st.error());
  // The commands Ur5Arm issues that do not poll with sleeps.
  if (auto m = d.GetRobotMode(t); !m) return CheckError("dashboard", m.error());
  else if (std::string_view(robot::RobotModeName(*m)).empty()) Finding("dashboard", "robot mode without a name");
  if (auto m = d.GetSafetyMode(t); !m) return CheckError("dashboard", m.error());
  else if (std::string_view(robot::SafetyModeName(*m)).empty()) Finding("dashboard", "safety mode without a name");
  if (auto p = d.Play(t); !p) return CheckError("dashboard", p.error());
  if (auto p = d.Stop(t); !p) return CheckError("dashboard", p.error());
  if (auto p = d.Command("PolyscopeVersion", t); !p) return CheckError("dashboard", p.error());
  else if (p->find('\n') != std::string::npos) Finding("dashboard", "reply line contains a newline");
  return true;
}

bool FuzzPrimary(const uint8_t* data, size_t size) {
  // Framing of ScriptClient::ReaderLoop: int32 length (including itself and the type byte),
  // 5 <= length <= 1 MiB, then the whole package to ParsePackage; the first error ends the stream.
  constexpr uint32_t kMaxPackage = 1 << 20;
  robot::ur::primary::State state;
  size_t at = 0;
  bool accepted = size > 0;
  while (size - at >= 4) {
    const uint32_t len = (uint32_t{data[at]} << 24) | (uint32_t{data[at + 1]} << 16) | (uint32_t{data[at + 2]} << 8) |
                         data[at + 3];
    if (len < 5 || len > kMaxPackage || len > size - at) {
      accepted = false;
      break;
    }
    const std::string_view pkg(reinterpret_cast<const char*>(data + at), len);
    at += len;
    auto st = robot::ur::primary::ParsePackage(pkg, state);
    if (!st) {
      accepted = CheckError("primary", st.error());
      break;
    }
    if (state.key_messages.size() > 64) state.key_messages.erase(state.key_messages.begin());
  }
  if (state.version && state.version->size() > size) Finding("primary", "version string longer than the input");
  for (const auto& k : state.key_messages)
    if (k.size() > size) Finding("primary", "key message longer than the input");
  return accepted && at == size;
}

bool FuzzModbus(const uint8_t* data, size_t size) {
  LoopbackPeer peer("modbus", data, size);
  robot::robotiq::RobotiqConfig c;
  c.host = "127.0.0.1";
  c.port = peer.port();
  c.response_timeout_ms = 2000;  // the peer hangs up after its bytes: libmodbus sees EOF, not a stall
  c.poll_interval_ms = 10;
  robot::robotiq::RobotiqGripper g(c);
  // Connect's own retry backoff starts at 50 ms: a 40 ms budget means one attempt per input.
  if (auto st = g.Connect(Millis(40)); !st) return CheckError("modbus", st.error());
  // FC04 status reads, as Status() / the move polls issue them: three responses from the stream.
  for (int k = 0; k < 3; ++k) {
    auto s = g.Status(Millis(2000));
    if (!s) return CheckError("modbus", s.error());
    if (!(s->position >= 0 && s->position <= 1) || !(s->requested >= 0 && s->requested <= 1))
      Finding("modbus", "gripper position outside [0, 1]");
  }
  return true;
}

}  // namespace tongs::fuzz
