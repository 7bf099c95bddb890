// Pick executor: pre-grasp -> straight approach along the grasp's approach axis -> close (object
// detection checked) -> lift -> retreat -> place -> home. Any fault aborts to a defined safe
// state (arm stopped, no program running, gripper halted but never opened on a held part) and
// the outcome names the stage and the error. The executor sees only robot::Arm and
// robot::Gripper, so it runs unchanged on the UR5 + Robotiq backends and on the loopback
// simulators (tests/robot).
#pragma once

#include <span>
#include <string>
#include <string_view>

#include "geometry/config_fields.h"
#include "geometry/types.h"
#include "robot/arm.h"
#include "robot/gripper.h"
#include "robot/kinematics.h"

namespace tongs::robot {

/// A grasp to execute, in the hand convention of GPD (DESIGN.md "Contracts", grasps.json): the
/// rotation columns of T_base_grasp are approach, binormal (closing direction), axis; its origin
/// is the palm centre, where the TCP must be when the fingers close. From a Planner Grasp g:
/// GraspToExecute{g.T_base_grasp, g.width_m, 0.0 /* config approach */, g.score}.
struct GraspToExecute {
  Isometry3 T_base_grasp = Isometry3::Identity();  ///< TCP target at closing, base frame
  double width_m = 0.0;           ///< object width between the fingers [m] (0: unknown)
  double approach_depth_m = 0.0;  ///< straight-line approach length before T_base_grasp [m]
                                  ///< (0: PickConfig::approach_distance_m)
  double score = 0.0;             ///< planner score, informational
};

/// A rigid transform as config fields: translation [m] and rotation vector (axis * angle) [rad],
/// the same parametrisation as a URScript pose p[x, y, z, rx, ry, rz].
struct PoseConfig {
  double x_m = 0, y_m = 0, z_m = 0;          ///< translation [m]
  double rx_rad = 0, ry_rad = 0, rz_rad = 0;  ///< rotation vector [rad]
  template <class V>
  void VisitFields(V& v) {
    v("x_m", x_m); v("y_m", y_m); v("z_m", z_m);
    v("rx_rad", rx_rad); v("ry_rad", ry_rad); v("rz_rad", rz_rad);
  }
  void Validate(std::string_view prefix) const;
  Isometry3 ToIsometry() const;
  static PoseConfig FromIsometry(const Isometry3& T);
};

/// Six joint angles as config fields [rad].
struct JointsConfig {
  double q0_rad = 0, q1_rad = 0, q2_rad = 0, q3_rad = 0, q4_rad = 0, q5_rad = 0;  ///< [rad]
  template <class V>
  void VisitFields(V& v) {
    v("q0_rad", q0_rad); v("q1_rad", q1_rad); v("q2_rad", q2_rad);
    v("q3_rad", q3_rad); v("q4_rad", q4_rad); v("q5_rad", q5_rad);
  }
  void Validate(std::string_view prefix) const;
  Joints ToJoints() const { return {q0_rad, q1_rad, q2_rad, q3_rad, q4_rad, q5_rad}; }
  static JointsConfig FromJoints(const Joints& q) { return {q[0], q[1], q[2], q[3], q[4], q[5]}; }
};

struct PickConfig {
  /// Camera extrinsics: maps camera coordinates into the base frame (grasps given in the
  /// camera frame are converted with it, GraspFromCamera).
  PoseConfig T_base_camera;
  /// Tool: the TCP (GPD hand frame: x approach, y closing, z axis, origin at the palm centre)
  /// in the flange frame. Default: palm 0.20 m out along the flange z axis with approach =
  /// flange z (rotation vector (0, pi/2, 0) maps x onto z); measure it for the mounted gripper.
  PoseConfig T_flange_tcp{0, 0, 0.20, 0, M_PI / 2, 0};
  JointsConfig home_q{0, -M_PI / 2, M_PI / 2, -M_PI / 2, -M_PI / 2, 0};  ///< start/end [rad]
  JointsConfig place_q{M_PI / 2, -M_PI / 2, M_PI / 2, -M_PI / 2, -M_PI / 2, 0};  ///< drop [rad]
  double approach_distance_m = 0.10;  ///< pre-grasp back-off along approach [m] (GPD: 0.1)
  double lift_m = 0.15;               ///< straight lift along base +z after closing [m]
  double approach_speed_m_s = 0.05;   ///< moveL speed for approach and lift [m/s]: slow near parts
  double transfer_speed_rad_s = 1.0;  ///< moveJ speed for pre-grasp / retreat / place [rad/s]
  double grip_speed = 0.5;            ///< gripper speed fraction [0, 1]
  double grip_force = 0.5;            ///< gripper force fraction [0, 1]
  double move_timeout_s = 30.0;       ///< per-motion timeout [s]: a stalled motion aborts
  double gripper_timeout_s = 15.0;    ///< per-gripper-command timeout [s]
  bool activate_gripper = true;       ///< run the activation sequence if not yet activated
  DhParams dh;                        ///< arm kinematics (UR5 nominal)

  template <class V>
  void VisitFields(V& v) {
    v("T_base_camera", T_base_camera);
    v("T_flange_tcp", T_flange_tcp);
    v("home_q", home_q);
    v("place_q", place_q);
    v("approach_distance_m", approach_distance_m);
    v("lift_m", lift_m);
    v("approach_speed_m_s", approach_speed_m_s);
    v("transfer_speed_rad_s", transfer_speed_rad_s);
    v("grip_speed", grip_speed);
    v("grip_force", grip_force);
    v("move_timeout_s", move_timeout_s);
    v("gripper_timeout_s", gripper_timeout_s);
    v("activate_gripper", activate_gripper);
    v("dh", dh);
  }
  void Validate(std::string_view prefix) const;
};

enum class PickStage {
  kIdle, kPrepare, kPreGrasp, kApproach, kClose, kLift, kRetreat, kPlace, kRelease, kHome, kDone,
};
inline constexpr EnumEntry<PickStage> kPickStageNames[] = {
    {"idle", PickStage::kIdle},       {"prepare", PickStage::kPrepare},
    {"pre_grasp", PickStage::kPreGrasp}, {"approach", PickStage::kApproach},
    {"close", PickStage::kClose},     {"lift", PickStage::kLift},
    {"retreat", PickStage::kRetreat}, {"place", PickStage::kPlace},
    {"release", PickStage::kRelease}, {"home", PickStage::kHome},
    {"done", PickStage::kDone},
};

struct PickOutcome {
  bool success = false;          ///< object picked and placed
  PickStage stage = PickStage::kIdle;  ///< last stage entered (where it failed if !success)
  RobotError error;              ///< kNone on success
  bool safe_state = false;       ///< abort path completed: arm stopped, gripper halted
  bool object_held = false;      ///< gripper reported an object at the end of the close stage
  std::string Summary() const;   ///< one line for logs and the CLI
};

/// Converts a grasp found in the camera frame into the base frame with config.T_base_camera.
GraspToExecute GraspFromCamera(const Isometry3& T_camera_grasp, double width_m,
                               double approach_depth_m, const PickConfig& config);

struct PickAttempt {
  int grasp_index = -1;  ///< index into the ranked list of the grasp tried (-1: none reachable)
  PickOutcome outcome;
};

class PickExecutor;
/// The entry point for `tongs detect`/`tongs pick` once the Planner is wired in: takes the
/// Planner's ranked grasps (best first, base frame), skips those that fail the reachability
/// filter (pre-grasp and grasp IK), and executes the first reachable one.
PickAttempt PickBestReachable(PickExecutor& executor, std::span<const GraspToExecute> ranked);

class PickExecutor {
 public:
  /// Validates the config (throws tongs::Error on bad fields).
  PickExecutor(Arm& arm, Gripper& gripper, const PickConfig& config);

  /// Pre-flight check without motion: both pre-grasp and grasp flange poses have IK solutions.
  bool Reachable(const GraspToExecute& grasp) const;

  /// Runs the whole sequence. Never throws; on a fault it runs the abort path and reports.
  PickOutcome Execute(const GraspToExecute& grasp);

 private:
  PickOutcome Abort(PickOutcome outcome);
  Arm& arm_;
  Gripper& gripper_;
  PickConfig config_;
};

}  // namespace tongs::robot
