// Loopback UR controller (robot-protocols §13) for tests and `tongs sim-robot`, bound to
// 127.0.0.1 by default with every port configurable (0 = ephemeral, for parallel ctest runs):
//   Dashboard   banner, newline framing (split / coalesced commands), robot-mode state machine
//               (POWER_OFF -> POWER_ON -> IDLE -> RUNNING with delays), loaded program, play/stop,
//               the 5 s protective-stop unlock rule, unknown-command text, stall injection;
//   secondary   VERSION message then 10 Hz ROBOT_STATE (47-byte ROBOT_MODE_DATA, JOINT_DATA,
//               CARTESIAN_INFO, plus an unknown sub-package); accepts URScript programs and the
//               special lines; a small interpreter runs the statements robot/ sends (movej, movel,
//               stopj, sleep, write_output_integer_register, socket_open of the reverse socket);
//   RTDE        V (protocol 1..max), v, O (frequency checked against the version, NOT_FOUND),
//               I (IN_USE across connections or claimed "fieldbus" inputs), S / P, U both ways at
//               the configured rate with real timing; closes a client that stops reading;
//   reverse     the external-control program's side: connects back to the PC, reads 8 x int32
//               with the keepalive of the previous message; on a timeout stopj + halt.
// Motion is simulated (trapezoidal profiles, moveL through the UR5 IK) at physics_hz, and
// protective stops / disconnects can be injected at a given fraction of the n-th motion.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "robot/arm.h"
#include "robot/kinematics.h"
#include "robot/net.h"

namespace tongs::robot::ur {

struct UrSimConfig {
  std::string host = "127.0.0.1";  ///< bind address (loopback only by default)
  int dashboard_port = 0;          ///< 0: ephemeral (tests); real controller 29999
  int secondary_port = 0;          ///< 0: ephemeral; real controller 30002
  int rtde_port = 0;               ///< 0: ephemeral; real controller 30004
  int major_version = 5;           ///< 5: e-Series (RTDE max 500 Hz); 3: CB3 (125 Hz)
  int minor_version = 9;           ///< reported controller minor version
  int max_protocol_version = 2;    ///< highest RTDE protocol accepted (1 or 2)
  double physics_hz = 125;         ///< simulation rate [Hz]
  double speed_scale = 1.0;        ///< motions run this many times faster (tests) [-]
  bool start_running = true;       ///< false: start in POWER_OFF (power-on tests)
  double power_on_delay_s = 0.2;   ///< POWER_ON -> IDLE [s]
  double brake_release_delay_s = 0.2;  ///< IDLE -> RUNNING [s]
  double unlock_delay_s = 5.0;     ///< protective stop unlock refused before this [s]
  double servo_speed_rad_s = M_PI;  ///< servoj rate limit per joint [rad/s]
  int send_stall_close_ms = 2000;  ///< close an RTDE client that does not read for this [ms]
  Joints initial_q{0, -M_PI / 2, M_PI / 2, -M_PI / 2, -M_PI / 2, 0};  ///< [rad]
  DhParams dh;                     ///< kinematics for TCP pose and moveL
};

enum class SimFault { kProtectiveStop, kDisconnect };

struct UrSimState {
  Joints q{};
  RobotMode robot_mode = RobotMode::kPowerOff;
  SafetyMode safety_mode = SafetyMode::kNormal;
  bool program_running = false;
  bool external_control = false;   ///< reverse socket connected and streaming
  std::string program_name;
  uint64_t programs_received = 0;
  uint64_t motions_started = 0;
  std::string last_script_error;   ///< runtime exception text of the last rejected program
  int32_t input_int_register_24 = 0;
  uint64_t watchdog_trips = 0;     ///< reverse-socket keepalive timeouts
};

class UrSim {
 public:
  explicit UrSim(const UrSimConfig& config);
  ~UrSim();
  RobotStatus Start();
  void Stop();
  uint16_t dashboard_port() const { return dashboard_.port(); }
  uint16_t secondary_port() const { return secondary_.port(); }
  uint16_t rtde_port() const { return rtde_.port(); }

  UrSimState state() const;
  void InjectProtectiveStop();
  /// Arms a fault at `fraction` of the n-th motion started from now (1 = the next one).
  void ArmFaultOnMotion(SimFault fault, int nth_motion, double fraction);
  /// Closes every client connection (Dashboard, secondary, RTDE, reverse) once.
  void DropConnections();
  void SetDashboardStall(bool stall);
  /// Marks an RTDE input as owned by a fieldbus adapter: setup requests get IN_USE.
  void ClaimInput(const std::string& name);

 private:
  struct Stmt;
  void AcceptLoop(net::Listener* listener, int kind);
  void DashboardSession(net::Socket s, uint64_t gen);
  void SecondarySession(net::Socket s, uint64_t gen);
  void RtdeSession(net::Socket s, uint64_t gen, int id);
  void ReverseSession(std::string host, int port, uint64_t program_gen);
  void PhysicsLoop();
  std::string DashboardReply(const std::string& line, bool* quit);
  void HandleScriptLocked(const std::string& name, const std::vector<std::string>& lines);
  void HandleSpecialLineLocked(const std::string& line);
  void ProtectiveStopLocked();
  void StopProgramLocked();
  void StepLocked(double dt, std::vector<std::pair<std::string, int>>* spawn);
  void Spawn(std::thread t);
  bool Dropped(uint64_t gen) const { return stop_ || drop_gen_.load() != gen; }

  UrSimConfig config_;
  net::Listener dashboard_, secondary_, rtde_;
  std::atomic<bool> stop_{false}, dashboard_stall_{false};
  std::atomic<uint64_t> drop_gen_{0};
  std::vector<std::thread> acceptors_;
  std::thread physics_;
  std::mutex threads_mu_;
  std::vector<std::thread> sessions_;

  mutable std::mutex mu_;
  struct Ctl;
  Ctl* ctl_ = nullptr;
};

}  // namespace tongs::robot::ur
