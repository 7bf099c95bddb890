#include "robot/robotiq/robotiq_sim.h"

#include <modbus.h>
#include <poll.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "robot/net.h"

namespace tongs::robot::robotiq {
namespace {
using Clock = std::chrono::steady_clock;
}

struct RobotiqSim::Impl {
  net::Listener listener;
  modbus_mapping_t* map = nullptr;
  // Emulated device state (guarded by mu_).
  Request req;
  Status st;
  double position = 0;       ///< actual finger position [byte units, continuous]
  double phase_left_s = 0;   ///< time left in activation / mode change
  bool motion_pending = false;
  uint8_t injected_fault = 0;
  int object_position = -1;
  uint8_t fault_on_move = 0;
  int moves_until_fault = 0;
};

RobotiqSim::RobotiqSim(const RobotiqSimConfig& config) : config_(config), impl_(new Impl) {
  impl_->object_position = config.object_position;
}

RobotiqSim::~RobotiqSim() {
  Stop();
  if (impl_->map) modbus_mapping_free(impl_->map);
  delete impl_;
}

RobotStatus RobotiqSim::Start() {
  if (auto st = impl_->listener.Listen(config_.host, static_cast<uint16_t>(config_.port)); !st) return st;
  port_ = impl_->listener.port();
  const int base = config_.base_address;
  impl_->map = modbus_mapping_new_start_address(0, 0, 0, 0, base, 8, base, 8);
  if (!impl_->map) return MakeRobotError(RobotErrorCode::kConnection, "modbus_mapping_new failed");
  stop_ = false;
  server_ = std::thread([this] { ServeLoop(); });
  emulator_ = std::thread([this] { EmulateLoop(); });
  return {};
}

void RobotiqSim::Stop() {
  stop_ = true;
  if (server_.joinable()) server_.join();
  if (emulator_.joinable()) emulator_.join();
  impl_->listener.Close();
}

void RobotiqSim::SetObjectPosition(int p) {
  std::lock_guard lock(mu_);
  impl_->object_position = p;
}
void RobotiqSim::InjectFault(uint8_t f) {
  std::lock_guard lock(mu_);
  impl_->injected_fault = f;
}
void RobotiqSim::InjectFaultOnMove(uint8_t f, int nth) {
  std::lock_guard lock(mu_);
  impl_->fault_on_move = f;
  impl_->moves_until_fault = std::max(1, nth);
}
void RobotiqSim::SetStalled(bool s) { stalled_ = s; }
void RobotiqSim::DropClient() {
  // Synchronous: returns once the server thread has closed its clients (bounded wait).
  drop_ = true;
  for (int i = 0; i < 500 && drop_ && !stop_; ++i) std::this_thread::sleep_for(Millis(10));
}
Status RobotiqSim::status() const {
  std::lock_guard lock(mu_);
  return impl_->st;
}
Request RobotiqSim::request() const {
  std::lock_guard lock(mu_);
  return impl_->req;
}

void RobotiqSim::ServeLoop() {
  // Several clients at once (a driver plus a diagnostic peer), each with its own libmodbus
  // context over the accepted socket; one poll() over the listener and all clients.
  struct Client {
    net::Socket socket;
    modbus_t* ctx = nullptr;
  };
  std::vector<Client> clients;
  auto drop = [](Client& c) {
    modbus_set_socket(c.ctx, -1);
    modbus_free(c.ctx);
    c.ctx = nullptr;
    c.socket.Close();
  };
  uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
  while (!stop_) {
    if (drop_) {
      for (auto& c : clients) drop(c);
      drop_ = false;
    }
    std::erase_if(clients, [](const Client& c) { return c.ctx == nullptr; });
    std::vector<pollfd> fds;
    fds.push_back({impl_->listener.fd(), POLLIN, 0});
    for (auto& c : clients) fds.push_back({c.socket.fd(), POLLIN, 0});
    if (::poll(fds.data(), fds.size(), 50) <= 0) continue;
    if (fds[0].revents & POLLIN) {
      auto s = impl_->listener.Accept(Millis(0));
      if (s) {
        Client c;
        c.socket = std::move(*s);
        c.ctx = modbus_new_tcp("127.0.0.1", port_);
        modbus_set_socket(c.ctx, c.socket.fd());
        modbus_set_indication_timeout(c.ctx, 1, 0);  // a truncated request cannot hang us
        clients.push_back(std::move(c));
      }
    }
    for (size_t i = 1; i < fds.size(); ++i) {
      if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      Client& c = clients[i - 1];
      const int n = modbus_receive(c.ctx, query);
      if (n == 0) continue;  // not for us
      if (n < 0) {           // closed, truncated or malformed: drop that client
        drop(c);
        continue;
      }
      if (stalled_) continue;
      const uint8_t fc = query[7];  // MBAP header is 7 bytes
      if (fc != 0x04 && fc != 0x10) {
        modbus_reply_exception(c.ctx, query, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
        continue;
      }
      std::lock_guard lock(mu_);
      const Request prev = impl_->req;
      modbus_reply(c.ctx, query, n, impl_->map);
      if (fc == 0x10) {
        Registers8 regs;
        for (int k = 0; k < 8; ++k) regs[k] = impl_->map->tab_registers[k];
        impl_->req = DecodeRequest(config_.model, UnpackRegisters(regs));
        OnRequestLocked(prev, impl_->req);
      }
      served_++;
    }
  }
  for (auto& c : clients)
    if (c.ctx) drop(c);
}

// Rule checks on each new request (§9.4 gFLT, §9.6).
void RobotiqSim::OnRequestLocked(const Request& prev, const Request& now) {
  Impl& s = *impl_;
  if (!now.act) {  // reset: clears faults and activation
    s.st = Status{};
    s.st.position = static_cast<uint8_t>(std::lround(s.position));
    s.injected_fault = 0;
    s.motion_pending = false;
    s.phase_left_s = 0;
    if (now.gto) s.st.fault = 0x07;  // an action without the activation bit
    return;
  }
  if (!prev.act && now.act) {  // activation starts
    s.st.act = true;
    s.st.imc = 1;
    s.st.fault = 0;
    s.phase_left_s = config_.activation_time_s;
  } else if (s.st.imc == 3 && config_.model == Model::k3Finger && now.mode != prev.mode) {
    s.st.imc = 2;  // mode change
    s.phase_left_s = config_.mode_change_time_s;
  }
  s.st.mode = static_cast<uint8_t>(now.mode);
  if (now.atr) {
    s.st.fault = 0x0B;
    return;
  }
  const bool gto_edge = now.gto && !prev.gto;
  const bool new_target = now.gto && prev.gto && now.position != prev.position;
  if (now.gto && (gto_edge || new_target)) {
    if (s.st.imc == 1) {
      s.st.fault = 0x05;  // action delayed: activation must complete first
    } else if (s.st.imc == 2) {
      s.st.fault = 0x06;  // action delayed: mode change must complete first
    }
    s.motion_pending = true;
    if (s.fault_on_move && --s.moves_until_fault == 0) {
      s.injected_fault = s.fault_on_move;
      s.fault_on_move = 0;
    }
  }
  s.st.gto = now.gto && s.st.imc == 3;
}

void RobotiqSim::EmulateLoop() {
  const double dt = 1.0 / config_.update_hz;
  auto next = Clock::now();
  while (!stop_) {
    next += std::chrono::microseconds(static_cast<int64_t>(dt * 1e6));
    std::this_thread::sleep_until(next);
    if (Clock::now() > next + std::chrono::milliseconds(100)) next = Clock::now();  // overload
    std::lock_guard lock(mu_);
    Impl& s = *impl_;
    const Request& r = s.req;
    if (s.injected_fault) s.st.fault = s.injected_fault;
    if (r.act && s.st.imc != 3 && s.st.imc != 0) {
      s.phase_left_s -= dt;
      if (s.phase_left_s <= 0) {
        s.st.imc = 3;
        if (s.st.fault == 0x05 || s.st.fault == 0x06) s.st.fault = 0;  // delayed action proceeds
      }
    }
    const bool frozen = s.injected_fault != 0;
    const double stroke_per_s = 255.0 / config_.full_stroke_s;
    if (r.act && r.atr && !frozen) {
      // Automatic release: open slowly to the mechanical limit, then fault 0x0F.
      s.position = std::max(0.0, s.position - 0.25 * stroke_per_s * dt);
      if (s.position <= 0) s.st.fault = 0x0F;
      s.st.gto = false;
    } else if (r.act && r.gto && s.st.imc == 3 && !frozen && s.st.fault == 0) {
      s.st.gto = true;
      s.st.position_echo = r.position;
      if (s.motion_pending) {
        s.motion_pending = false;
        s.st.sta = 0;
        s.st.detect = {0, 0, 0, 0};
      }
      if (s.st.sta == 0) {
        const double speed = stroke_per_s * (0.25 + 0.75 * r.speed / 255.0);
        const double target = r.position;
        const double step = speed * dt;
        const bool closing = target > s.position;
        double next_pos = closing ? std::min(target, s.position + step) : std::max(target, s.position - step);
        const int obj = s.object_position;
        if (closing && obj >= 0 && next_pos >= obj && target > obj) {
          // Contact while closing: all fingers stop on the object.
          next_pos = obj;
          s.st.sta = 2;
          s.st.detect = {2, 2, 2, 0};
          s.st.current = static_cast<uint8_t>(10 + r.force / 4);
        } else if (next_pos == target) {
          s.st.sta = 3;
          s.st.detect = {3, 3, 3, 3};
          s.st.current = 0;
        }
        s.position = next_pos;
      }
    }
    s.st.position = static_cast<uint8_t>(std::lround(s.position));
    // 2F reports the object in gOBJ (detect[0]); keep sta consistent with it.
    const Registers8 regs = PackRegisters(EncodeStatus(config_.model, s.st));
    for (int k = 0; k < 8; ++k) s.map->tab_input_registers[k] = regs[k];
  }
}

}  // namespace tongs::robot::robotiq
