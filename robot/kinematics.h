// UR5 forward and closed-form inverse kinematics (robot-protocols §11), in the raw DH frames:
// frame 0 = the controller base frame (the one actual_TCP_pose uses), frame 6 = the tool flange.
// IK after K. P. Hawkins, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10
// Arms" (2013): q1 (2 branches) -> q5 (2) -> q6 -> q3 (2) -> q2 -> q4, 8 solutions at most.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

#include "geometry/types.h"
#include "robot/arm.h"

namespace tongs::robot {

/// Standard DH parameters (all theta offsets zero; alpha = {pi/2, 0, 0, pi/2, -pi/2, 0}).
struct DhParams {
  double d1 = 0.089159;  ///< [m] UR5 (CB3) nominal
  double a2 = -0.42500;  ///< [m]
  double a3 = -0.39225;  ///< [m]
  double d4 = 0.10915;   ///< [m]
  double d5 = 0.09465;   ///< [m]
  double d6 = 0.0823;    ///< [m]

  static DhParams Ur5() { return {}; }
  static DhParams Ur5e() { return {0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996}; }

  template <class V>
  void VisitFields(V& v) {
    v("d1_m", d1); v("a2_m", a2); v("a3_m", a3); v("d4_m", d4); v("d5_m", d5); v("d6_m", d6);
  }
  void Validate(std::string_view prefix) const;
};

/// Joint limits [rad]; UR5 CB3: +-2 pi on every joint (robot-protocols §11.3).
struct JointLimits {
  Joints lower{-2 * M_PI, -2 * M_PI, -2 * M_PI, -2 * M_PI, -2 * M_PI, -2 * M_PI};
  Joints upper{2 * M_PI, 2 * M_PI, 2 * M_PI, 2 * M_PI, 2 * M_PI, 2 * M_PI};
  bool Contains(const Joints& q) const;
};

/// T_base_flange for joint angles q (raw DH, robot-protocols §11.2).
Isometry3 ForwardKinematics(const Joints& q, const DhParams& dh = DhParams::Ur5());

/// All closed-form solutions for T_base_flange, angles wrapped to (-pi, pi]. Returns the count
/// (0..8). At a wrist singularity (sin q5 ~ 0) q6 is free and set to q6_desired.
size_t InverseKinematics(const Isometry3& T_base_flange, std::array<Joints, 8>& solutions,
                         const DhParams& dh = DhParams::Ur5(), double q6_desired = 0.0);

struct IkOptions {
  DhParams dh;                 ///< kinematic parameters
  JointLimits limits;          ///< solutions are shifted by 2 pi into the limits, else dropped
  std::array<double, 6> weights{1, 1, 1, 1, 1, 1};  ///< per-joint distance weights
  double min_sin_q5 = 1e-3;    ///< reject wrist-singular solutions (|sin q5| below) [-]
  double min_sin_q3 = 1e-3;    ///< reject elbow-singular solutions (|sin q3| below) [-]
  double fk_tolerance_m = 1e-6;  ///< drop solutions whose FK misses the target by more [m]
};

/// The solution nearest (weighted joint distance) to q_current among those inside the limits
/// and away from singularities, each joint taken as the 2 pi equivalent closest to q_current.
std::optional<Joints> InverseKinematicsNearest(const Isometry3& T_base_flange,
                                               const Joints& q_current,
                                               const IkOptions& options = {});

/// Reachability filter the Planner applies per grasp: the TCP pose T_base_tcp and its
/// pre-grasp, backed off by pregrasp_distance_m along the TCP x axis (the GPD approach axis),
/// both have an IK solution within limits and away from singularities. T_flange_tcp is the tool.
bool Reachable(const Isometry3& T_base_tcp, const Isometry3& T_flange_tcp,
               double pregrasp_distance_m = 0.10, const IkOptions& options = {});

}  // namespace tongs::robot
