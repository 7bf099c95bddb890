// tongs sim-robot: the loopback UR controller and Robotiq Modbus TCP gripper of robot/, bound to
// 127.0.0.1 by default, for `tongs pick` and manual poking (nc, URSim-style clients). Runs until
// SIGINT / SIGTERM or --duration-s.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "cli.h"
#include "geometry/error.h"
#include "robot/kinematics.h"
#include "robot/pick.h"
#include "robot/robotiq/robotiq_sim.h"
#include "robot/ur/ur_sim.h"

namespace tongs::cli {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void OnSignal(int) { g_stop = true; }

struct SimRobotFlags {
  std::string host = "127.0.0.1";
  int ur_base_port = 30000;
  int gripper_port = 15020;
  std::string gripper_model = "3f";
  bool cb3 = false;
  double speed_scale = 1.0;
  int object_position = 140;
  double unlock_delay_s = 5.0;
  double duration_s = 0;
  int protective_stop_on_motion = 0;
  std::string write_demo_grasps;
};

/// A grasps.json (schema tongs.grasps/1, the fields `tongs pick` reads) with one grasp the
/// simulated arm reaches: the palm frame of a comfortable configuration under the default tool.
void WriteDemoGrasps(const std::string& path) {
  const robot::PickConfig pc;
  const Isometry3 T = robot::ForwardKinematics({0.3, -1.3, 1.7, -1.9, -1.57, 0.2}) * pc.T_flange_tcp.ToIsometry();
  nlohmann::json m = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) m.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
  nlohmann::json j = {{"schema", "tongs.grasps/1"},
                      {"input", "sim-robot demo"},
                      {"grasps", {{{"rank", 1}, {"score", 1.0}, {"width_m", 0.04}, {"T_base_grasp", m}}}}};
  std::ofstream out(path);
  if (!out) throw IoError("cannot write ", path);
  out << j.dump(2) << "\n";
}

Command RegisterSimRobot(CLI::App& root, CommonFlags& f) {
  static SimRobotFlags s;
  CLI::App* sub = root.add_subcommand("sim-robot", "Run the loopback UR5 controller and Robotiq gripper (127.0.0.1)");
  sub->add_option("--host", s.host, "Bind address (keep 127.0.0.1 unless you know why)")->capture_default_str();
  sub->add_option("--ur-base-port", s.ur_base_port,
                  "UR port base: Dashboard BASE-1, secondary BASE+2, RTDE BASE+4 (matches ur5://HOST:BASE); 0: ephemeral")
      ->capture_default_str()
      ->check(CLI::Range(0, 65531));
  sub->add_option("--gripper-port", s.gripper_port, "Robotiq Modbus TCP port; 0: ephemeral")->capture_default_str()->check(CLI::Range(0, 65535));
  sub->add_option("--gripper-model", s.gripper_model, "Gripper: 3f | 2f85")->check(CLI::IsMember({"3f", "2f85"}))->capture_default_str();
  sub->add_flag("--cb3", s.cb3, "Report a CB3 controller (3.14: RTDE max 125 Hz) instead of e-Series 5.9 (500 Hz)");
  sub->add_option("--speed-scale", s.speed_scale, "Run motions this many times faster")->check(CLI::Range(0.1, 100.0))->capture_default_str();
  sub->add_option("--object-position", s.object_position, "Finger position byte where an object is met; -1: none")
      ->check(CLI::Range(-1, 255))->capture_default_str();
  sub->add_option("--unlock-delay-s", s.unlock_delay_s, "Protective-stop unlock refused before this [s]")->capture_default_str();
  sub->add_option("--protective-stop-on-motion", s.protective_stop_on_motion, "Inject a protective stop halfway through motion N (0: never)");
  sub->add_option("--duration-s", s.duration_s, "Stop after this many seconds (0: until SIGINT/SIGTERM)")->capture_default_str();
  sub->add_option("--write-demo-grasps", s.write_demo_grasps, "Write a grasps.json with one grasp the simulated arm reaches, then run");
  AddCommonFlags(*sub, f, kJson);
  return {sub, [&f] {
            if (!s.write_demo_grasps.empty()) WriteDemoGrasps(s.write_demo_grasps);
            robot::ur::UrSimConfig uc;
            uc.host = s.host;
            if (s.ur_base_port > 0) {
              uc.dashboard_port = s.ur_base_port - 1;
              uc.secondary_port = s.ur_base_port + 2;
              uc.rtde_port = s.ur_base_port + 4;
            }
            if (s.cb3) {
              uc.major_version = 3;
              uc.minor_version = 14;
            }
            uc.speed_scale = s.speed_scale;
            uc.unlock_delay_s = s.unlock_delay_s;
            robot::ur::UrSim ur(uc);
            if (auto st = ur.Start(); !st) throw st.error().ToError();
            if (s.protective_stop_on_motion > 0) ur.ArmFaultOnMotion(robot::ur::SimFault::kProtectiveStop, s.protective_stop_on_motion, 0.5);
            robot::robotiq::RobotiqSimConfig gc;
            gc.host = s.host;
            gc.port = s.gripper_port;
            gc.model = s.gripper_model == "3f" ? robot::robotiq::Model::k3Finger : robot::robotiq::Model::k2F85;
            gc.object_position = s.object_position;
            robot::robotiq::RobotiqSim gripper(gc);
            if (auto st = gripper.Start(); !st) throw st.error().ToError();
            if (f.json) {
              nlohmann::json j = {{"host", s.host},
                                  {"dashboard_port", ur.dashboard_port()},
                                  {"secondary_port", ur.secondary_port()},
                                  {"rtde_port", ur.rtde_port()},
                                  {"gripper_port", gripper.port()}};
              std::printf("%s\n", j.dump().c_str());
            } else {
              std::printf("sim-robot: UR5 (%s) Dashboard %s:%u, secondary :%u, RTDE :%u; Robotiq %s Modbus TCP :%u\n",
                          s.cb3 ? "CB3 3.14" : "e-Series 5.9", s.host.c_str(), ur.dashboard_port(), ur.secondary_port(),
                          ur.rtde_port(), s.gripper_model.c_str(), gripper.port());
              std::printf("  try: tongs pick --arm ur5://%s:%d --gripper robotiq%s://%s:%u --grasp-json FILE\n", s.host.c_str(),
                          s.ur_base_port, s.gripper_model == "3f" ? "3f" : "2f", s.host.c_str(), gripper.port());
            }
            std::fflush(stdout);
            std::signal(SIGINT, OnSignal);
            std::signal(SIGTERM, OnSignal);
            const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(s.duration_s);
            while (!g_stop && (s.duration_s <= 0 || std::chrono::steady_clock::now() < end))
              std::this_thread::sleep_for(std::chrono::milliseconds(100));
            gripper.Stop();
            ur.Stop();
            return 0;
          }};
}

const Register kRegister(RegisterSimRobot);

}  // namespace
}  // namespace tongs::cli
