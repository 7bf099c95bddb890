// UR5 backend of robot::Arm (CB3 and e-Series):
//   state    RTDE (30004) at the controller's rate (125 / 500 Hz) or a configured one;
//   motion   URScript programs over the secondary interface (30002): moveJ / moveL programs that
//            write a started / done marker into output int registers 24 / 25, watched over RTDE;
//   stream   the external-control program (robot-protocols §7.1): the robot connects back to a
//            reverse socket on this PC and reads 8 x int32 per cycle with a keepalive timeout
//            (the watchdog: on a missed message the robot runs stopj(4.0) and halts);
//   recover  Dashboard (29999): power on, brake release, unlock protective stop (5 s rule), stop.
// Channels reconnect with exponential backoff inside the caller's timeout; a reconnect of RTDE
// is a full handshake.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>

#include "robot/arm.h"
#include "robot/ur/dashboard_client.h"
#include "robot/ur/rtde_client.h"
#include "robot/ur/script_client.h"

namespace tongs::robot::ur {

struct Ur5Config {
  std::string host = "127.0.0.1";   ///< controller address
  int dashboard_port = 29999;       ///< Dashboard server
  int secondary_port = 30002;       ///< secondary client interface (URScript in)
  int rtde_port = 30004;            ///< RTDE
  double rtde_frequency_hz = 0;     ///< 0: controller maximum (125 CB3 / 500 e-Series) [Hz]
  std::string pc_host = "127.0.0.1";  ///< this PC as the robot reaches it (reverse socket)
  int reverse_port = 50001;         ///< reverse-socket port on this PC (0: ephemeral)
  int keepalive_timeout_ms = 100;   ///< reverse-socket read budget per message [ms]; URCL uses
                                    ///< 20 ms, more tolerates a loaded non-RT PC (§15)
  double servo_lookahead_s = 0.1;   ///< servoj lookahead [s], 0.03..0.2
  double servo_gain = 300;          ///< servoj gain, 100..2000
  int io_timeout_ms = 2000;         ///< per request / reply on any channel [ms]
  int move_start_timeout_ms = 5000;  ///< a sent program must report "started" within [ms]
  bool power_on = true;             ///< Connect() powers on and releases brakes when needed
  int backoff_initial_ms = 50;      ///< first reconnect delay [ms] (doubles)
  int backoff_max_ms = 1000;        ///< reconnect delay cap [ms]

  template <class V>
  void VisitFields(V& v) {
    v("host", host);
    v("dashboard_port", dashboard_port);
    v("secondary_port", secondary_port);
    v("rtde_port", rtde_port);
    v("rtde_frequency_hz", rtde_frequency_hz);
    v("pc_host", pc_host);
    v("reverse_port", reverse_port);
    v("keepalive_timeout_ms", keepalive_timeout_ms);
    v("servo_lookahead_s", servo_lookahead_s);
    v("servo_gain", servo_gain);
    v("io_timeout_ms", io_timeout_ms);
    v("move_start_timeout_ms", move_start_timeout_ms);
    v("power_on", power_on);
    v("backoff_initial_ms", backoff_initial_ms);
    v("backoff_max_ms", backoff_max_ms);
  }
  void Validate(std::string_view prefix) const;
  /// Ports from a base like 30000 (dashboard base-1, secondary base+2, RTDE base+4).
  void SetPortsFromBase(int base);
};

/// The RTDE output recipe the backend uses.
std::vector<std::string> Ur5RtdeOutputs();

class Ur5Arm final : public Arm {
 public:
  explicit Ur5Arm(const Ur5Config& config);  ///< validates (throws tongs::Error)
  ~Ur5Arm() override;

  RobotStatus Connect(Millis timeout) override;
  void Disconnect() override;
  bool Connected() const override;
  RobotResult<ArmState> State(Millis timeout) override;
  RobotStatus MoveJ(const Joints& q, const MotionLimits& limits, Millis timeout) override;
  RobotStatus MoveL(const Isometry3& T_base_flange, const MotionLimits& limits, Millis timeout) override;
  RobotStatus StartStreaming(StreamMode mode, Millis timeout) override;
  RobotStatus StreamTarget(const Joints& target) override;
  RobotStatus StopStreaming(Millis timeout) override;
  RobotStatus Stop(Millis timeout) override;
  RobotStatus RecoverProtectiveStop(Millis timeout) override;

  DashboardClient& dashboard() { return dashboard_; }
  RtdeClient& rtde() { return *rtde_; }
  /// Sets RTDE input_int_register_24 (free for applications: upper range, §15).
  RobotStatus SetInputRegister(int32_t value, Millis timeout);
  bool streaming() const { return streaming_.load(); }

 private:
  RobotStatus EnsureChannels(Millis timeout);
  RobotResult<ArmState> Decode(const RtdeSample& s) const;
  RobotStatus RunMotion(const std::string& program, uint32_t id, const char* what, Millis timeout);
  void StreamLoop(std::chrono::steady_clock::duration period);

  Ur5Config config_;
  DashboardClient dashboard_;
  std::unique_ptr<RtdeClient> rtde_;
  ScriptClient script_;
  std::mutex motion_mu_;  ///< one motion at a time
  uint32_t next_move_id_;

  // Streaming (reverse socket).
  net::Listener reverse_listener_;
  net::Socket reverse_socket_;
  std::thread stream_thread_;
  std::atomic<bool> streaming_{false}, stream_stop_{false}, stream_failed_{false};
  std::mutex stream_mu_;
  Joints stream_target_{};
  StreamMode stream_mode_ = StreamMode::kServoJ;
};

}  // namespace tongs::robot::ur
