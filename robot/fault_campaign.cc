#include "robot/fault_campaign.h"

#include <poll.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <sstream>

#include "geometry/random.h"
#include "robot/kinematics.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/robotiq/robotiq_sim.h"
#include "robot/ur/ur5_arm.h"
#include "robot/ur/ur_sim.h"

namespace tongs::robot {
namespace {

using Clock = std::chrono::steady_clock;

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}
double Since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

}  // namespace

// ------------------------------------------------------------------------------ FaultProxy

FaultProxy::FaultProxy(uint16_t upstream_port) : upstream_(upstream_port) {}
FaultProxy::~FaultProxy() { Stop(); }

RobotStatus FaultProxy::Start() {
  if (auto st = listener_.Listen("127.0.0.1", 0); !st) return st;
  acceptor_ = std::thread([this] { AcceptLoop(); });
  return {};
}

void FaultProxy::Stop() {
  stop_ = true;
  if (acceptor_.joinable()) acceptor_.join();
  std::vector<std::thread> pumps;
  {
    std::lock_guard lock(mu_);
    pumps.swap(pumps_);
  }
  for (auto& t : pumps) t.join();
  listener_.Close();
}

void FaultProxy::Drop() { ++drop_gen_; }
void FaultProxy::Stall(Millis d) {
  stall_until_ns_ = NowNs() + std::chrono::duration_cast<std::chrono::nanoseconds>(d).count();
}
void FaultProxy::TruncateNext() { truncate_ = true; }
void FaultProxy::ReorderNext() { reorder_ = true; }

void FaultProxy::AcceptLoop() {
  while (!stop_) {
    auto c = listener_.Accept(Millis(20));
    if (!c) continue;
    auto s = net::Connect("127.0.0.1", upstream_, Millis(500));
    if (!s) continue;  // the client sees its connection closed, as with a dead controller
    std::lock_guard lock(mu_);
    pumps_.emplace_back([this, client = std::move(*c), server = std::move(*s)]() mutable {
      Pump(std::move(client), std::move(server));
    });
  }
}

void FaultProxy::Pump(net::Socket client, net::Socket server) {
  const uint64_t gen = drop_gen_.load();
  std::string held;  // a chunk being reordered
  int64_t held_since = 0;
  char buf[16384];
  const Millis send_t(1000);
  while (!stop_ && drop_gen_.load() == gen) {
    const int64_t now = NowNs();
    const int64_t stall = stall_until_ns_.load();
    if (now < stall) {  // a stalled link: nothing moves either way
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::min<int64_t>(stall - now, 10'000'000)));
      continue;
    }
    if (!held.empty() && now - held_since > 50'000'000) {  // no second chunk came: send it late
      if (!net::SendAll(client.fd(), held, send_t)) break;
      held.clear();
    }
    pollfd fds[2] = {{client.fd(), POLLIN, 0}, {server.fd(), POLLIN, 0}};
    if (::poll(fds, 2, 10) <= 0) continue;
    if (NowNs() < stall_until_ns_.load()) continue;  // the stall began while we waited
    if (fds[0].revents) {
      const ssize_t k = ::recv(client.fd(), buf, sizeof buf, MSG_DONTWAIT);
      if (k == 0 || (k < 0 && errno != EAGAIN && errno != EINTR)) break;
      if (k > 0 && !net::SendAll(server.fd(), buf, static_cast<size_t>(k), send_t)) break;
    }
    if (fds[1].revents) {
      const ssize_t k = ::recv(server.fd(), buf, sizeof buf, MSG_DONTWAIT);
      if (k == 0 || (k < 0 && errno != EAGAIN && errno != EINTR)) break;
      if (k <= 0) continue;
      const size_t n = static_cast<size_t>(k);
      if (truncate_.exchange(false)) {  // part of the chunk, then the connection dies
        (void)net::SendAll(client.fd(), buf, n / 2, send_t);
        break;
      }
      if (!held.empty()) {
        if (!net::SendAll(client.fd(), buf, n, send_t) || !net::SendAll(client.fd(), held, send_t)) break;
        held.clear();
        continue;
      }
      if (reorder_.exchange(false)) {
        held.assign(buf, n);
        held_since = now;
        continue;
      }
      if (!net::SendAll(client.fd(), buf, n, send_t)) break;
    }
  }
  client.Shutdown();
  server.Shutdown();
}

// ------------------------------------------------------------------------------- episodes

namespace {

struct Cell {
  std::unique_ptr<ur::UrSim> ur_sim;
  std::unique_ptr<robotiq::RobotiqSim> gripper_sim;
  std::unique_ptr<FaultProxy> dashboard, secondary, rtde, modbus;
  std::unique_ptr<ur::Ur5Arm> arm;
  std::unique_ptr<robotiq::RobotiqGripper> gripper;
  ~Cell() {
    // Clients first (they may be talking through the proxies), then the links, then the sims.
    gripper.reset();
    arm.reset();
    for (auto* p : {&modbus, &rtde, &secondary, &dashboard}) p->reset();
    gripper_sim.reset();
    ur_sim.reset();
  }
};

constexpr int kObjectPosition = 140;

RobotStatus BuildCell(const CampaignConfig& cfg, Cell& c) {
  ur::UrSimConfig uc;
  uc.speed_scale = cfg.speed_scale;
  uc.physics_hz = 250;
  uc.unlock_delay_s = 0.05;
  uc.power_on_delay_s = 0.01;
  uc.brake_release_delay_s = 0.01;
  uc.send_stall_close_ms = 1000;
  c.ur_sim = std::make_unique<ur::UrSim>(uc);
  if (auto st = c.ur_sim->Start(); !st) return st;
  robotiq::RobotiqSimConfig gc;
  gc.activation_time_s = 0.02;
  gc.mode_change_time_s = 0.01;
  gc.full_stroke_s = 0.05;
  gc.update_hz = 200;
  gc.object_position = kObjectPosition;
  c.gripper_sim = std::make_unique<robotiq::RobotiqSim>(gc);
  if (auto st = c.gripper_sim->Start(); !st) return st;
  c.dashboard = std::make_unique<FaultProxy>(c.ur_sim->dashboard_port());
  c.secondary = std::make_unique<FaultProxy>(c.ur_sim->secondary_port());
  c.rtde = std::make_unique<FaultProxy>(c.ur_sim->rtde_port());
  c.modbus = std::make_unique<FaultProxy>(c.gripper_sim->port());
  for (auto* p : {c.dashboard.get(), c.secondary.get(), c.rtde.get(), c.modbus.get()})
    if (auto st = p->Start(); !st) return st;
  ur::Ur5Config ac;
  ac.dashboard_port = c.dashboard->port();
  ac.secondary_port = c.secondary->port();
  ac.rtde_port = c.rtde->port();
  ac.reverse_port = 0;
  ac.io_timeout_ms = 500;
  ac.move_start_timeout_ms = 1000;
  ac.backoff_initial_ms = 10;
  ac.backoff_max_ms = 100;
  c.arm = std::make_unique<ur::Ur5Arm>(ac);
  if (auto st = c.arm->Connect(Millis(3000)); !st) return st;
  robotiq::RobotiqConfig rc;
  rc.host = "127.0.0.1";
  rc.port = c.modbus->port();
  rc.response_timeout_ms = 200;
  rc.poll_interval_ms = 10;
  c.gripper = std::make_unique<robotiq::RobotiqGripper>(rc);
  return c.gripper->Connect(Millis(1000));
}

struct Event {
  double at_s = 0;
  int fault = -1;    ///< FaultKind, or -1 for "end the gripper server stall"
  double param = 0;  ///< [0, 1): picks the link / duration / code
};

std::vector<Event> Schedule(const CampaignConfig& cfg, int index) {
  const auto idx = static_cast<uint64_t>(index);
  const uint32_t n = RandomBelow(static_cast<uint32_t>(cfg.max_faults + 1), cfg.seed, idx, 0);
  std::vector<Event> ev;
  for (uint32_t k = 0; k < n; ++k) {
    Event e;
    e.fault = static_cast<int>(RandomBelow(kNumFaultKinds, cfg.seed, idx, 1 + 3 * k));
    e.at_s = RandomUniform(cfg.seed, idx, 2 + 3 * k) * cfg.fault_window_s;
    e.param = RandomUniform(cfg.seed, idx, 3 + 3 * k);
    ev.push_back(e);
  }
  return ev;
}

Millis StallDuration(double param) { return Millis(50 + static_cast<int>(param * 1450.0)); }

// Applies one fault; gripper server stalls queue their own end.
void Inject(Cell& c, const Event& e, std::vector<Event>& pending, double now_s) {
  const double p = e.param;
  const double p2 = std::fmod(p * 7.0, 1.0);  // a second, independent-looking choice
  switch (static_cast<FaultKind>(e.fault)) {
    case FaultKind::kArmLinkDrop:
      c.dashboard->Drop();
      c.secondary->Drop();
      c.rtde->Drop();
      break;
    case FaultKind::kArmLinkStall: (p < 0.5 ? c.rtde : c.secondary)->Stall(StallDuration(p2)); break;
    case FaultKind::kArmLinkTruncate: (p < 0.4 ? c.rtde : p < 0.8 ? c.secondary : c.dashboard)->TruncateNext(); break;
    case FaultKind::kArmLinkReorder: (p < 0.5 ? c.rtde : c.secondary)->ReorderNext(); break;
    case FaultKind::kProtectiveStop: c.ur_sim->InjectProtectiveStop(); break;
    case FaultKind::kControllerDrop: c.ur_sim->DropConnections(); break;
    case FaultKind::kGripperLinkDrop: c.modbus->Drop(); break;
    case FaultKind::kGripperLinkStall: c.modbus->Stall(StallDuration(p)); break;
    case FaultKind::kGripperLinkTruncate: c.modbus->TruncateNext(); break;
    case FaultKind::kGripperFault: {
      static constexpr uint8_t kCodes[] = {0x0A, 0x0B, 0x0D, 0x0E, 0x0F};  // minor and major (§9.4)
      c.gripper_sim->InjectFault(kCodes[static_cast<size_t>(p * 5.0) % 5]);
      break;
    }
    case FaultKind::kGripperServerStall:
      c.gripper_sim->SetStalled(true);
      pending.push_back({now_s + StallDuration(p).count() / 1000.0, -1, 0});
      break;
    case FaultKind::kGripperServerDrop: c.gripper_sim->DropClient(); break;
    case FaultKind::kNoObject: c.gripper_sim->SetObjectPosition(-1); break;
  }
}

}  // namespace

namespace {

// One episode; the cell is handed to `keep` (when given) instead of being torn down here, so the
// campaign can tear it down on another thread while the next episode runs (teardown joins the
// simulators' and clients' threads: ~0.15 s, a third of an episode).
EpisodeResult RunEpisode(const CampaignConfig& cfg, int index, std::unique_ptr<Cell>* keep) {
  EpisodeResult res;
  res.index = index;
  try {
    const auto t_setup = Clock::now();
    std::unique_ptr<Cell> owned;
    RobotStatus built;
    for (int attempt = 0; attempt < 3; ++attempt) {  // a loaded machine may miss a connect budget
      owned.reset();
      owned = std::make_unique<Cell>();
      built = BuildCell(cfg, *owned);
      if (built) break;
    }
    Cell& cell = *owned;
    res.setup_s = Since(t_setup);
    if (!built) {
      res.violation = "setup failed: " + built.error().ToString();
      return res;
    }
    PickConfig pc;
    pc.move_timeout_s = 5;
    pc.gripper_timeout_s = 3;
    pc.approach_speed_m_s = 0.1;
    PickExecutor executor(*cell.arm, *cell.gripper, pc);
    // The grasp of tests/robot/pick_test.cc: the TCP pose of a comfortable configuration.
    GraspToExecute grasp;
    grasp.T_base_grasp = ForwardKinematics({0.3, -1.3, 1.7, -1.9, -1.57, 0.2}) * pc.T_flange_tcp.ToIsometry();
    grasp.width_m = 0.04;

    std::vector<Event> events = Schedule(cfg, index);
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
    double first_fault_s = -1;
    const auto t0 = Clock::now();
    std::thread injector([&] {
      std::unique_lock lock(mu);
      for (;;) {
        std::sort(events.begin(), events.end(), [](const Event& a, const Event& b) { return a.at_s < b.at_s; });
        if (events.empty() || done) break;
        const Event e = events.front();
        const auto when = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(e.at_s));
        if (cv.wait_until(lock, when, [&] { return done; })) break;
        events.erase(events.begin());
        if (e.fault < 0) {
          cell.gripper_sim->SetStalled(false);
          continue;
        }
        Inject(cell, e, events, Since(t0));
        if (first_fault_s < 0) first_fault_s = Since(t0);
        res.injected.push_back(static_cast<FaultKind>(e.fault));
      }
    });
    res.outcome = executor.Execute(grasp);
    res.execute_s = Since(t0);
    {
      std::lock_guard lock(mu);
      done = true;
    }
    cv.notify_all();
    injector.join();
    cell.gripper_sim->SetStalled(false);  // a stall that outlived the pick ends with the episode

    // Safe state as the simulators see it, within the episode bound.
    const double bound = cfg.episode_bound_s;
    if (res.execute_s > bound) res.violation = "Execute took " + std::to_string(res.execute_s) + " s";
    const Joints q_return = cell.ur_sim->state().q;
    Joints prev = q_return;
    bool rest = false;
    double rest_s = res.execute_s;
    while (res.violation.empty()) {
      std::this_thread::sleep_for(Millis(5));  // > one physics step (4 ms): still q means no motion
      const ur::UrSimState st = cell.ur_sim->state();
      double dq = 0;
      for (int j = 0; j < 6; ++j) dq = std::max(dq, std::abs(st.q[j] - prev[j]));
      prev = st.q;
      const robotiq::Status g = cell.gripper_sim->status();
      const bool fingers_moving = g.gto && g.sta == 0 && g.fault == 0;
      if (!st.program_running && dq < 1e-9 && !fingers_moving) {
        rest = true;
        rest_s = Since(t0);
        break;
      }
      if (Since(t0) > bound) res.violation = "not at rest " + std::to_string(bound) + " s after the start";
    }
    if (rest) {
      double moved = 0;
      for (int j = 0; j < 6; ++j) moved = std::max(moved, std::abs(prev[j] - q_return[j]));
      const robotiq::Request last = cell.gripper_sim->request();
      if (!res.outcome.success && res.outcome.safe_state && moved > 0.05)
        res.violation = "arm moved " + std::to_string(moved) + " rad after the executor reported a safe state";
      // Opening is the release stage's job (the part is over the place pose); before it, an
      // abort must keep a held part (PickExecutor::Abort halts the fingers, never opens them).
      else if (res.outcome.object_held && !res.outcome.success && res.outcome.stage != PickStage::kRelease &&
               last.gto && last.position == 0)
        res.violation = "gripper opened on a held part during the abort";
    }
    res.safe = rest && res.violation.empty();
    if (first_fault_s >= 0) res.time_to_safe_s = std::max(0.0, rest_s - first_fault_s);
    if (keep) *keep = std::move(owned);
  } catch (const std::exception& e) {
    res.violation = std::string("exception: ") + e.what();
  }
  return res;
}

}  // namespace

EpisodeResult RunFaultEpisode(const CampaignConfig& cfg, int index) { return RunEpisode(cfg, index, nullptr); }

CampaignReport RunFaultCampaign(const CampaignConfig& cfg, const std::function<void(const EpisodeResult&)>& progress) {
  CampaignReport r;
  const auto t0 = Clock::now();
  std::thread reaper;  // tears down the previous episode's cell while this one runs
  for (int i = 0; i < cfg.episodes; ++i) {
    std::unique_ptr<Cell> cell;
    EpisodeResult e = RunEpisode(cfg, i, &cell);
    if (reaper.joinable()) reaper.join();
    reaper = std::thread([c = std::move(cell)]() mutable { c.reset(); });
    ++r.episodes;
    r.mean_setup_s += e.setup_s / cfg.episodes;
    r.mean_execute_s += e.execute_s / cfg.episodes;
    for (FaultKind k : e.injected) ++r.injected[static_cast<size_t>(k)];
    if (e.safe) {
      ++r.safe;
      if (e.outcome.success) ++r.succeeded;
      else ++r.aborted_safe;
      if (!e.outcome.safe_state && !e.outcome.success) ++r.executor_unconfirmed;
    } else {
      r.failures.push_back(e);
    }
    if (e.time_to_safe_s >= 0 && e.safe) r.time_to_safe_s.push_back(e.time_to_safe_s);
    std::string key = "done";
    if (!e.outcome.success) {
      key = std::string(EnumName(kPickStageNames, e.outcome.stage)) + " " +
            std::string(EnumName(kRobotErrorCodeNames, e.outcome.error.code));
      if (!e.outcome.safe_state) key += " (unconfirmed)";
    }
    ++r.outcomes[key];
    if (progress) progress(e);
  }
  if (reaper.joinable()) reaper.join();
  r.wall_s = Since(t0);
  if (!r.time_to_safe_s.empty()) {
    std::vector<double> t = r.time_to_safe_s;
    std::sort(t.begin(), t.end());
    auto q = [&](double f) { return t[std::min(t.size() - 1, static_cast<size_t>(std::ceil(f * t.size())) - 1)]; };
    r.median_time_to_safe_s = q(0.5);
    r.p99_time_to_safe_s = q(0.99);
    r.worst_time_to_safe_s = t.back();
  }
  return r;
}

std::string CampaignReport::Summary() const {
  std::ostringstream o;
  char line[160];
  std::snprintf(line, sizeof line, "fault campaign: %d episodes in %.1f s (per episode: setup %.3f s, pick %.3f s)\n",
                episodes, wall_s, mean_setup_s, mean_execute_s);
  o << line;
  std::snprintf(line, sizeof line,
                "  safe state reached: %d / %d (picks completed %d, aborted to a safe state %d, of which the "
                "executor could not confirm %d)\n",
                safe, episodes, succeeded, aborted_safe, executor_unconfirmed);
  o << line;
  uint64_t total = 0;
  for (uint64_t n : injected) total += n;
  o << "  faults injected: " << total << "\n";
  for (const auto& e : kFaultKindNames) {
    std::snprintf(line, sizeof line, "    %-22.*s %8llu\n", static_cast<int>(std::string_view(e.name).size()),
                  std::string_view(e.name).data(), static_cast<unsigned long long>(injected[static_cast<size_t>(e.value)]));
    o << line;
  }
  std::snprintf(line, sizeof line,
                "  time to safe state (%zu episodes with a fault): median %.3f s, p99 %.3f s, worst %.3f s\n",
                time_to_safe_s.size(), median_time_to_safe_s, p99_time_to_safe_s, worst_time_to_safe_s);
  o << line;
  std::vector<std::pair<int, std::string>> by_count;
  for (const auto& [k, n] : outcomes) by_count.emplace_back(-n, k);
  std::sort(by_count.begin(), by_count.end());
  o << "  outcomes (stage, error):\n";
  for (const auto& [n, k] : by_count) {
    std::snprintf(line, sizeof line, "    %-44s %8d\n", k.c_str(), -n);
    o << line;
  }
  for (const auto& f : failures) {
    o << "  FAILED episode " << f.index << ": " << f.violation << " (" << f.outcome.Summary() << "; faults:";
    for (FaultKind k : f.injected) o << " " << EnumName(kFaultKindNames, k);
    o << ")\n";
  }
  return o.str();
}

}  // namespace tongs::robot
