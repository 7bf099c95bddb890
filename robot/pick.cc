#include "robot/pick.h"

#include <cmath>

namespace tongs::robot {
namespace {

Millis Seconds(double s) { return Millis(static_cast<int64_t>(std::ceil(s * 1000.0))); }

bool Finite(const Isometry3& T) { return T.matrix().allFinite(); }

}  // namespace

void PoseConfig::Validate(std::string_view prefix) const {
  for (double v : {x_m, y_m, z_m, rx_rad, ry_rad, rz_rad})
    TONGS_CHECK(std::isfinite(v), prefix, "pose fields must be finite, got ", v);
  TONGS_CHECK(std::abs(x_m) < 10 && std::abs(y_m) < 10 && std::abs(z_m) < 10, prefix,
              "translation must be within 10 m, got (", x_m, ", ", y_m, ", ", z_m, ")");
}

Isometry3 PoseConfig::ToIsometry() const {
  Isometry3 T = Isometry3::Identity();
  const Vec3 rv(rx_rad, ry_rad, rz_rad);
  const double angle = rv.norm();
  if (angle > 1e-15) T.linear() = Eigen::AngleAxisd(angle, rv / angle).toRotationMatrix();
  T.translation() = Vec3(x_m, y_m, z_m);
  return T;
}

PoseConfig PoseConfig::FromIsometry(const Isometry3& T) {
  const Eigen::AngleAxisd aa(T.linear());
  const Vec3 rv = aa.axis() * aa.angle();
  return {T.translation().x(), T.translation().y(), T.translation().z(), rv.x(), rv.y(), rv.z()};
}

void JointsConfig::Validate(std::string_view prefix) const {
  for (double v : {q0_rad, q1_rad, q2_rad, q3_rad, q4_rad, q5_rad})
    TONGS_CHECK(std::isfinite(v) && std::abs(v) <= 2 * M_PI, prefix, "joint angles must be within +-2 pi rad, got ", v);
}

void PickConfig::Validate(std::string_view prefix) const {
  const std::string p(prefix);
  T_base_camera.Validate(p + "T_base_camera.");
  T_flange_tcp.Validate(p + "T_flange_tcp.");
  home_q.Validate(p + "home_q.");
  place_q.Validate(p + "place_q.");
  dh.Validate(p + "dh.");
  TONGS_CHECK(approach_distance_m > 0 && approach_distance_m <= 0.5, prefix, "approach_distance_m must be in (0, 0.5], got ", approach_distance_m);
  TONGS_CHECK(lift_m >= 0 && lift_m <= 0.5, prefix, "lift_m must be in [0, 0.5], got ", lift_m);
  TONGS_CHECK(approach_speed_m_s > 0 && approach_speed_m_s <= 3.0, prefix, "approach_speed_m_s must be in (0, 3], got ", approach_speed_m_s);
  TONGS_CHECK(transfer_speed_rad_s > 0 && transfer_speed_rad_s <= 3.14, prefix, "transfer_speed_rad_s must be in (0, 3.14], got ", transfer_speed_rad_s);
  TONGS_CHECK(grip_speed >= 0 && grip_speed <= 1, prefix, "grip_speed must be in [0, 1], got ", grip_speed);
  TONGS_CHECK(grip_force >= 0 && grip_force <= 1, prefix, "grip_force must be in [0, 1], got ", grip_force);
  TONGS_CHECK(move_timeout_s > 0 && move_timeout_s <= 600, prefix, "move_timeout_s must be in (0, 600], got ", move_timeout_s);
  TONGS_CHECK(gripper_timeout_s > 0 && gripper_timeout_s <= 600, prefix, "gripper_timeout_s must be in (0, 600], got ", gripper_timeout_s);
}

std::string PickOutcome::Summary() const {
  const std::string stage_name(EnumName(kPickStageNames, stage));
  if (success) return "pick succeeded (object placed)";
  return "pick failed at " + stage_name + ": " + error.ToString() +
         (safe_state ? "; arm stopped, gripper halted (safe state)" : "; SAFE STATE NOT CONFIRMED") +
         (object_held ? "; object still held" : "");
}

GraspToExecute GraspFromCamera(const Isometry3& T_camera_grasp, double width_m, double approach_depth_m,
                               const PickConfig& config) {
  GraspToExecute g;
  g.T_base_grasp = config.T_base_camera.ToIsometry() * T_camera_grasp;
  g.width_m = width_m;
  g.approach_depth_m = approach_depth_m;
  return g;
}

PickExecutor::PickExecutor(Arm& arm, Gripper& gripper, const PickConfig& config)
    : arm_(arm), gripper_(gripper), config_(config) {
  config_.Validate("pick.");
}

bool PickExecutor::Reachable(const GraspToExecute& g) const {
  if (!Finite(g.T_base_grasp)) return false;
  IkOptions ik;
  ik.dh = config_.dh;
  const double d = g.approach_depth_m > 0 ? g.approach_depth_m : config_.approach_distance_m;
  return robot::Reachable(g.T_base_grasp, config_.T_flange_tcp.ToIsometry(), d, ik);
}

PickOutcome PickExecutor::Abort(PickOutcome out) {
  // Safe state: no motion, no program; the gripper keeps whatever it holds (rGTO = 0 halts the
  // fingers, it never opens them over the workspace).
  const Millis t = Seconds(config_.move_timeout_s);
  const RobotStatus arm_stop = arm_.Stop(t);
  const RobotStatus grip_halt = gripper_.Halt(Seconds(config_.gripper_timeout_s));
  out.safe_state = static_cast<bool>(arm_stop) &&
                   (grip_halt || out.error.code == RobotErrorCode::kGripperFault);
  if (!arm_stop) out.error.message += " (stop failed: " + arm_stop.error().ToString() + ")";
  return out;
}

PickOutcome PickExecutor::Execute(const GraspToExecute& g) {
  PickOutcome out;
  out.stage = PickStage::kPrepare;
  auto fail = [&](RobotError e) {
    out.error = std::move(e);
    return Abort(out);
  };
  const Millis move_t = Seconds(config_.move_timeout_s);
  const Millis grip_t = Seconds(config_.gripper_timeout_s);
  if (!Finite(g.T_base_grasp) || !(g.width_m >= 0) || !(g.approach_depth_m >= 0)) {
    out.error = MakeRobotError(RobotErrorCode::kInvalidArgument, "grasp: non-finite pose or negative width/depth");
    out.safe_state = true;  // nothing moved
    return out;
  }
  // Frames: flange targets from TCP targets, T_base_flange = T_base_tcp * T_tcp_flange.
  const Isometry3 T_tcp_flange = config_.T_flange_tcp.ToIsometry().inverse(Eigen::Isometry);
  const double approach_m = g.approach_depth_m > 0 ? g.approach_depth_m : config_.approach_distance_m;
  const Isometry3 T_base_tcp_pre = g.T_base_grasp * Eigen::Translation<Scalar, 3>(-approach_m, 0, 0);
  Isometry3 T_base_tcp_lift = g.T_base_grasp;
  T_base_tcp_lift.translation().z() += config_.lift_m;
  const Isometry3 T_base_flange_pre = T_base_tcp_pre * T_tcp_flange;
  const Isometry3 T_base_flange_grasp = g.T_base_grasp * T_tcp_flange;
  const Isometry3 T_base_flange_lift = T_base_tcp_lift * T_tcp_flange;

  auto state = arm_.State(move_t);
  if (!state) return fail(state.error());
  if (const auto e = SafetyModeError(state->safety_mode); e != RobotErrorCode::kNone)
    return fail(MakeRobotError(e, "arm safety mode ", SafetyModeName(state->safety_mode)));
  IkOptions ik;
  ik.dh = config_.dh;
  const auto q_pre = InverseKinematicsNearest(T_base_flange_pre, state->q, ik);
  const auto q_grasp = q_pre ? InverseKinematicsNearest(T_base_flange_grasp, *q_pre, ik) : std::nullopt;
  const auto q_lift = q_grasp ? InverseKinematicsNearest(T_base_flange_lift, *q_grasp, ik) : std::nullopt;
  if (!q_pre || !q_grasp || !q_lift) {
    out.error = MakeRobotError(RobotErrorCode::kUnreachable, !q_pre ? "pre-grasp" : !q_grasp ? "grasp" : "lift",
                               " pose has no IK solution within joint limits");
    out.safe_state = true;  // nothing moved
    return out;
  }
  // Gripper ready and open before moving in.
  auto gs = gripper_.Status(grip_t);
  if (!gs) return fail(gs.error());
  if (!gs->activated) {
    if (!config_.activate_gripper)
      return fail(MakeRobotError(RobotErrorCode::kNotReady, "gripper not activated (activate_gripper is off)"));
    if (auto st = gripper_.Activate(grip_t); !st) return fail(st.error());
  }
  if (auto o = gripper_.Open(config_.grip_speed, config_.grip_force, grip_t); !o) return fail(o.error());

  MotionLimits transfer;
  transfer.joint_speed_rad_s = config_.transfer_speed_rad_s;
  MotionLimits slow;
  slow.tool_speed_m_s = config_.approach_speed_m_s;

  out.stage = PickStage::kPreGrasp;
  if (auto st = arm_.MoveJ(*q_pre, transfer, move_t); !st) return fail(st.error());
  out.stage = PickStage::kApproach;  // straight along the grasp's approach axis
  if (auto st = arm_.MoveL(T_base_flange_grasp, slow, move_t); !st) return fail(st.error());
  out.stage = PickStage::kClose;
  auto closed = gripper_.Close(config_.grip_speed, config_.grip_force, grip_t);
  if (!closed) return fail(closed.error());
  if (!closed->object_detected()) {
    // Nothing between the fingers: open and back out along the approach axis, then report.
    out.error = MakeRobotError(RobotErrorCode::kNoObject, "gripper closed to ", closed->position, " without contact");
    auto o = gripper_.Open(config_.grip_speed, config_.grip_force, grip_t);
    auto back = arm_.MoveL(T_base_flange_pre, slow, move_t);
    if (!o || !back) return Abort(out);
    out.safe_state = true;
    return out;
  }
  out.object_held = true;
  out.stage = PickStage::kLift;
  if (auto st = arm_.MoveL(T_base_flange_lift, slow, move_t); !st) return fail(st.error());
  auto held = gripper_.Status(grip_t);
  if (!held) return fail(held.error());
  if (!held->object_detected()) {
    out.object_held = false;
    return fail(MakeRobotError(RobotErrorCode::kObjectLost, "object no longer detected after lift"));
  }
  out.stage = PickStage::kRetreat;
  if (auto st = arm_.MoveJ(config_.home_q.ToJoints(), transfer, move_t); !st) return fail(st.error());
  out.stage = PickStage::kPlace;
  if (auto st = arm_.MoveJ(config_.place_q.ToJoints(), transfer, move_t); !st) return fail(st.error());
  held = gripper_.Status(grip_t);
  if (!held) return fail(held.error());
  if (!held->object_detected()) {
    out.object_held = false;
    return fail(MakeRobotError(RobotErrorCode::kObjectLost, "object dropped during transfer"));
  }
  out.stage = PickStage::kRelease;
  if (auto o = gripper_.Open(config_.grip_speed, config_.grip_force, grip_t); !o) return fail(o.error());
  out.object_held = false;
  out.stage = PickStage::kHome;
  if (auto st = arm_.MoveJ(config_.home_q.ToJoints(), transfer, move_t); !st) return fail(st.error());
  out.stage = PickStage::kDone;
  out.success = true;
  out.safe_state = true;
  return out;
}

PickAttempt PickBestReachable(PickExecutor& executor, std::span<const GraspToExecute> ranked) {
  PickAttempt a;
  for (size_t i = 0; i < ranked.size(); ++i) {
    if (!executor.Reachable(ranked[i])) continue;
    a.grasp_index = static_cast<int>(i);
    a.outcome = executor.Execute(ranked[i]);
    return a;
  }
  a.outcome.error = MakeRobotError(RobotErrorCode::kUnreachable, "none of ", ranked.size(),
                                   " grasps passes the reachability filter");
  a.outcome.safe_state = true;
  return a;
}

}  // namespace tongs::robot
