// tongs pick: detect -> the best reachable grasp -> execute, on a UR5 + Robotiq gripper (or on
// `tongs sim-robot`). Grasps come from the Planner on --input (default: the demo scene), or
// from a grasps.json of an earlier `tongs detect` with --grasp-json.
#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli.h"
#include "common.h"
#include "geometry/error.h"
#include "robot/grasps_json.h"
#include "robot/pick.h"
#include "robot/robot_url.h"
#include "robot/robotiq/robotiq_gripper.h"
#include "robot/ur/ur5_arm.h"

namespace tongs::cli {
namespace {

struct PickFlags {
  std::string arm_url;
  std::string gripper_url;
  std::string grasp_json;
  std::string frame = "base";
  double approach_m = 0.10;
  double lift_m = 0.15;
  double connect_timeout_s = 30;
  std::vector<double> scene_offset_m;  ///< where the detected scene's origin sits in the robot base frame
};

/// grasps.json (schema tongs.grasps/1): the parser is robot::ParseGraspsJson (robot/grasps_json.h).
std::vector<robot::GraspToExecute> ReadGrasps(const std::string& path, const PickFlags& p, const robot::PickConfig& cfg) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot read ", path);
  std::ostringstream text;
  text << in.rdbuf();
  return robot::ParseGraspsJson(text.str(), path, p.frame == "camera", cfg);
}

Command RegisterPick(CLI::App& root, CommonFlags& f) {
  static PickFlags p;
  CLI::App* sub = root.add_subcommand("pick", "Pick the best reachable grasp with a UR5 and a Robotiq gripper");
  sub->add_option("--arm", p.arm_url, "ur5://HOST[:BASE] (BASE: 30000 layout, e.g. sim-robot's --ur-base-port)")->required();
  sub->add_option("--gripper", p.gripper_url, "robotiq3f://HOST[:PORT] or robotiq2f://HOST[:PORT] (Modbus TCP, default 502)")->required();
  sub->add_option("--grasp-json", p.grasp_json, "grasps.json from `tongs detect` (ranked, best first); default: detect now")
      ->check(CLI::ExistingFile);
  sub->add_option("--frame", p.frame, "Frame of the grasps in the file")->check(CLI::IsMember({"base", "camera"}))->capture_default_str();
  sub->add_option("--approach-m", p.approach_m, "Straight approach length along the approach axis [m]")->capture_default_str();
  sub->add_option("--lift-m", p.lift_m, "Lift after closing [m]")->capture_default_str();
  sub->add_option("--scene-offset", p.scene_offset_m,
                  "Origin of the detected cloud's frame in the robot base frame, x y z [m] "
                  "(default: 0.45 0 0 for the demo scene, 0 0 0 for --input)")
      ->expected(3);
  sub->add_option("--connect-timeout-s", p.connect_timeout_s, "Connection budget per device [s]")->capture_default_str();
  AddCommonFlags(*sub, f, kConfig | kInput | kMode | kSamples | kThreads | kSeed | kDeadline | kJson);
  return {sub, [&f] {
            robot::PickConfig cfg;
            cfg.approach_distance_m = p.approach_m;
            cfg.lift_m = p.lift_m;
            cfg.Validate("pick.");
            std::vector<robot::GraspToExecute> grasps;
            if (!p.grasp_json.empty()) {
              grasps = ReadGrasps(p.grasp_json, p, cfg);
            } else {
              // Detect: the Planner's ranked grasps, base frame (clouds are in the base frame).
              const PlannerConfig pc = ConfigFromFlags(f);
              const Input in = LoadInput(f, DepthFlags{});
              Planner planner(pc);
              const Deadline dl = f.deadline_ms ? Deadline::In(*f.deadline_ms) : Deadline::Never();
              const Result& r = planner.plan(ObservationOf(in), dl);
              // The demo scene's frame is the table centre; it stands 0.45 m in front of the robot
              // unless --scene-offset says otherwise (file inputs: their base frame is the robot's).
              Vec3 offset = f.input.empty() ? Vec3(0.45, 0.0, 0.0) : Vec3::Zero();
              if (p.scene_offset_m.size() == 3) offset = Vec3(p.scene_offset_m[0], p.scene_offset_m[1], p.scene_offset_m[2]);
              for (const Grasp& g : r.grasps) {
                Isometry3 T = g.T_base_grasp;
                T.translation() += offset;
                grasps.push_back({T, g.width_m, g.depth_m, g.score});
              }
              if (grasps.empty()) throw RuntimeError("pick: no grasp detected on ", in.name);
              if (!f.json) std::printf("detected %zu grasps on %s\n", grasps.size(), in.name.c_str());
            }
            robot::ur::Ur5Config ac;
            if (auto st = robot::ParseArmUrl(p.arm_url, ac); !st) throw InvalidInput("--arm: ", st.error().message);
            robot::robotiq::RobotiqConfig gc;
            if (auto st = robot::ParseGripperUrl(p.gripper_url, gc); !st) throw InvalidInput("--gripper: ", st.error().message);
            robot::ur::Ur5Arm arm(ac);
            robot::robotiq::RobotiqGripper gripper(gc);
            const robot::Millis t(static_cast<int64_t>(p.connect_timeout_s * 1000));
            if (auto st = arm.Connect(t); !st) throw st.error().ToError();
            if (auto st = gripper.Connect(t); !st) throw st.error().ToError();
            robot::PickExecutor executor(arm, gripper, cfg);
            const robot::PickAttempt a = robot::PickBestReachable(executor, grasps);
            if (f.json) {
              nlohmann::json j = {{"success", a.outcome.success},
                                  {"grasp_rank", a.grasp_index + 1},
                                  {"stage", std::string(EnumName(robot::kPickStageNames, a.outcome.stage))},
                                  {"error", a.outcome.success ? "" : a.outcome.error.ToString()},
                                  {"safe_state", a.outcome.safe_state},
                                  {"object_held", a.outcome.object_held}};
              std::printf("%s\n", j.dump().c_str());
            } else {
              std::printf("grasp %d of %zu: %s\n", a.grasp_index + 1, grasps.size(), a.outcome.Summary().c_str());
            }
            arm.Disconnect();
            gripper.Disconnect();
            return a.outcome.success ? 0 : 1;
          }};
}

const Register kRegister(RegisterPick);

}  // namespace
}  // namespace tongs::cli
