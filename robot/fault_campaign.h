// Robot fault campaign (issue #10): seeded, randomised faults against the loopback controllers
// while PickExecutor runs a pick, thousands of episodes, each of which must end in a defined
// safe state within a bounded time.
//
// One episode: a fresh UrSim + RobotiqSim, each port behind a FaultProxy (a TCP relay on
// 127.0.0.1 that can drop, stall, truncate or reorder the byte stream), the real Ur5Arm and
// RobotiqGripper clients connected through the proxies, and one PickExecutor::Execute. A
// schedule drawn from (seed, episode) injects 0..3 faults at random moments of the pick: link
// faults through the proxies, and controller faults through the simulators (protective stop,
// controller-side disconnect, gripper fault codes, a stalled or dropped gripper server, no
// object). The episode passes when Execute returned within the bound and the cell is at rest as
// the simulators see it: no program running, joints still, fingers not moving, and a part the
// executor reported held was not released. Time to safe state = from the first injected fault
// until Execute has returned and the simulators report rest.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "robot/net.h"
#include "robot/pick.h"

namespace tongs::robot {

/// TCP relay 127.0.0.1:port() -> 127.0.0.1:upstream with fault injection. Thread-safe.
class FaultProxy {
 public:
  explicit FaultProxy(uint16_t upstream_port);
  ~FaultProxy();
  FaultProxy(const FaultProxy&) = delete;
  FaultProxy& operator=(const FaultProxy&) = delete;

  RobotStatus Start();
  void Stop();
  uint16_t port() const { return listener_.port(); }

  void Drop();                    ///< closes every open connection now; new ones are accepted
  void Stall(Millis duration);    ///< forwards nothing, either way, for `duration`
  void TruncateNext();            ///< next server->client chunk: forward part of it, then close
  void ReorderNext();             ///< next server->client chunk is sent after the one following it

 private:
  void AcceptLoop();
  void Pump(net::Socket client, net::Socket server);

  uint16_t upstream_;
  net::Listener listener_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> drop_gen_{0};
  std::atomic<int64_t> stall_until_ns_{0};  ///< steady_clock time in ns
  std::atomic<bool> truncate_{false}, reorder_{false};
  std::thread acceptor_;
  std::mutex mu_;
  std::vector<std::thread> pumps_;
};

enum class FaultKind : uint8_t {
  kArmLinkDrop,       ///< every UR connection (Dashboard, secondary, RTDE) closed
  kArmLinkStall,      ///< the RTDE or secondary link stalls 50..1500 ms
  kArmLinkTruncate,   ///< an RTDE / secondary / Dashboard chunk cut short, connection closed
  kArmLinkReorder,    ///< two RTDE / secondary chunks swapped
  kProtectiveStop,    ///< controller protective stop
  kControllerDrop,    ///< the controller closes every client connection
  kGripperLinkDrop,   ///< Modbus connection closed by the link
  kGripperLinkStall,  ///< Modbus link stalls 50..1500 ms
  kGripperLinkTruncate,  ///< a Modbus response cut short, connection closed
  kGripperFault,      ///< the gripper raises a fault code (minor or major)
  kGripperServerStall,   ///< the gripper stops answering for 50..1500 ms
  kGripperServerDrop,    ///< the gripper server drops its client
  kNoObject,          ///< nothing between the fingers
};
inline constexpr size_t kNumFaultKinds = 13;
inline constexpr EnumEntry<FaultKind> kFaultKindNames[] = {
    {"arm_link_drop", FaultKind::kArmLinkDrop},         {"arm_link_stall", FaultKind::kArmLinkStall},
    {"arm_link_truncate", FaultKind::kArmLinkTruncate}, {"arm_link_reorder", FaultKind::kArmLinkReorder},
    {"protective_stop", FaultKind::kProtectiveStop},    {"controller_drop", FaultKind::kControllerDrop},
    {"gripper_link_drop", FaultKind::kGripperLinkDrop}, {"gripper_link_stall", FaultKind::kGripperLinkStall},
    {"gripper_link_truncate", FaultKind::kGripperLinkTruncate}, {"gripper_fault", FaultKind::kGripperFault},
    {"gripper_server_stall", FaultKind::kGripperServerStall}, {"gripper_server_drop", FaultKind::kGripperServerDrop},
    {"no_object", FaultKind::kNoObject},
};

struct CampaignConfig {
  uint64_t seed = 1;            ///< same seed, same fault schedule (timing of the reaction varies)
  int episodes = 100;           ///< episodes to run
  int max_faults = 3;           ///< faults per episode are drawn from 0..max_faults
  double fault_window_s = 0.25; ///< faults land uniformly in [0, window] after Execute starts [s]
                                ///< (a fault-free pick at speed_scale 200 takes ~0.23 s)
  double episode_bound_s = 20;  ///< an episode that has not reached a safe state by then fails [s]
  double speed_scale = 200;     ///< simulated motions run this many times faster [-]
};

struct EpisodeResult {
  int index = 0;
  std::vector<FaultKind> injected;  ///< faults actually injected while Execute ran
  PickOutcome outcome;
  bool safe = false;            ///< ended at rest within the bound (the campaign's criterion)
  std::string violation;        ///< why not, when !safe
  double setup_s = 0;           ///< simulators, links and clients up and connected [s]
  double execute_s = 0;         ///< Execute wall time [s]
  double time_to_safe_s = -1;   ///< first fault -> safe state [s]; -1 without an injected fault
};

struct CampaignReport {
  int episodes = 0, safe = 0, succeeded = 0, aborted_safe = 0, executor_unconfirmed = 0;
  std::array<uint64_t, kNumFaultKinds> injected{};  ///< per FaultKind
  std::vector<double> time_to_safe_s;               ///< episodes with at least one fault
  double worst_time_to_safe_s = 0, p99_time_to_safe_s = 0, median_time_to_safe_s = 0;
  double wall_s = 0;
  double mean_setup_s = 0, mean_execute_s = 0;      ///< per episode [s]
  std::vector<EpisodeResult> failures;              ///< every episode with !safe
  /// Episodes per outcome: "done", or "<stage> <error code>" with " (unconfirmed)" when the
  /// executor could not confirm its safe state (Stop or Halt failed on a still-faulty link).
  std::map<std::string, int> outcomes;
  std::string Summary() const;                      ///< the table `tongs fault-campaign` prints
};

/// Runs one episode (index selects its schedule within config.seed). Never throws.
EpisodeResult RunFaultEpisode(const CampaignConfig& config, int index);
/// Runs config.episodes episodes in order; `progress` (optional) is called after each.
CampaignReport RunFaultCampaign(const CampaignConfig& config,
                                const std::function<void(const EpisodeResult&)>& progress = {});

}  // namespace tongs::robot
