// UR5 FK/IK: the reference anchor at q = 0 and FK(IK(FK(q))) over 10,000 random configurations.
#include "robot/kinematics.h"

#include <gtest/gtest.h>

#include "geometry/random.h"

namespace tongs::robot {
namespace {

Joints RandomJoints(uint64_t seed, uint64_t i) {
  Joints q;
  for (int j = 0; j < 6; ++j) q[j] = -M_PI + 2 * M_PI * static_cast<double>(RandomBits(seed, i, j) >> 11) * 0x1.0p-53;
  return q;
}

double AngleDiff(double a, double b) { return std::abs(std::remainder(a - b, 2 * M_PI)); }

TEST(Kinematics, ZeroConfigurationAnchor) {
  // robot-protocols §11.1: flange at (a2 + a3, -(d4 + d6), d1 - d5) for q = 0.
  const Isometry3 T = ForwardKinematics(Joints{});
  const DhParams dh;
  EXPECT_NEAR(T.translation().x(), dh.a2 + dh.a3, 1e-12);
  EXPECT_NEAR(T.translation().y(), -(dh.d4 + dh.d6), 1e-12);
  EXPECT_NEAR(T.translation().z(), dh.d1 - dh.d5, 1e-12);
  EXPECT_NEAR(T.translation().x(), -0.81725, 1e-9);  // the reference's printed digits
  EXPECT_NEAR(T.translation().y(), -0.19145, 1e-9);
  EXPECT_NEAR(T.translation().z(), -0.00549, 2e-6);
}

TEST(Kinematics, IkReproducesFkOver10000RandomConfigurations) {
  size_t total_solutions = 0, recovered = 0;
  double worst_m = 0, worst_rot = 0;
  for (uint64_t i = 0; i < 10000; ++i) {
    const Joints q = RandomJoints(7, i);
    const Isometry3 T = ForwardKinematics(q);
    std::array<Joints, 8> sols;
    const size_t n = InverseKinematics(T, sols, DhParams::Ur5(), q[5]);
    ASSERT_GE(n, 1u) << "config " << i;
    ASSERT_LE(n, 8u);
    total_solutions += n;
    bool found = false;
    for (size_t s = 0; s < n; ++s) {
      const Isometry3 Ts = ForwardKinematics(sols[s]);
      const double dp = (Ts.translation() - T.translation()).norm();
      const double dr = (Ts.linear() - T.linear()).norm();
      worst_m = std::max(worst_m, dp);
      worst_rot = std::max(worst_rot, dr);
      ASSERT_LT(dp, 1e-9) << "config " << i << " solution " << s;
      ASSERT_LT(dr, 1e-9) << "config " << i << " solution " << s;
      double dq = 0;
      for (int j = 0; j < 6; ++j) dq = std::max(dq, AngleDiff(sols[s][j], q[j]));
      found |= dq < 1e-6;
    }
    recovered += found;
  }
  // Every configuration is one of its own IK branches (away from measure-zero singularities).
  EXPECT_EQ(recovered, 10000u);
  // Random targets generically give 8 solutions (fewer where an elbow branch is out of reach).
  EXPECT_GT(total_solutions, 10000u * 6);
  RecordProperty("worst_position_error_m", std::to_string(worst_m));
}

TEST(Kinematics, NearestSolutionIsTheCurrentConfiguration) {
  for (uint64_t i = 0; i < 200; ++i) {
    const Joints q = RandomJoints(11, i);
    if (std::abs(std::sin(q[4])) < 0.05 || std::abs(std::sin(q[2])) < 0.05) continue;
    Joints near = q;
    for (int j = 0; j < 6; ++j) near[j] += 1e-4 * (j + 1) * ((i % 2) ? 1 : -1);
    const auto best = InverseKinematicsNearest(ForwardKinematics(q), near);
    ASSERT_TRUE(best.has_value());
    for (int j = 0; j < 6; ++j) EXPECT_NEAR((*best)[j], q[j], 1e-7) << "config " << i;
  }
}

TEST(Kinematics, JointLimitsAndWrapping) {
  const Joints q{-2.5, -1.2, 1.4, -1.7, -1.5, 0.2};
  IkOptions opt;
  // Current configuration one turn up on the base: the solution takes the 2 pi equivalent.
  Joints cur = q;
  cur[0] += 2 * M_PI;
  auto s = InverseKinematicsNearest(ForwardKinematics(q), cur, opt);
  ASSERT_TRUE(s.has_value());
  EXPECT_NEAR((*s)[0], q[0] + 2 * M_PI, 1e-9);
  // Limits that exclude every branch of the base joint: no solution.
  opt.limits.lower[0] = 2.0;
  opt.limits.upper[0] = 2.1;
  EXPECT_FALSE(InverseKinematicsNearest(ForwardKinematics(q), q, opt).has_value());
}

TEST(Kinematics, UnreachableAndNonFiniteTargets) {
  std::array<Joints, 8> sols;
  Isometry3 far = Isometry3::Identity();
  far.translation() = Vec3(2.0, 0.0, 0.3);  // beyond the 0.85 m reach
  EXPECT_EQ(InverseKinematics(far, sols), 0u);
  Isometry3 nan = Isometry3::Identity();
  nan.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(InverseKinematics(nan, sols), 0u);
  EXPECT_FALSE(InverseKinematicsNearest(far, Joints{}).has_value());
}

TEST(Kinematics, ReachabilityFilterChecksPreGraspToo) {
  Isometry3 T_flange_tcp = Isometry3::Identity();
  T_flange_tcp.linear() = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitY()).toRotationMatrix();
  T_flange_tcp.translation() = Vec3(0, 0, 0.2);
  // A top-down grasp in front of the robot (approach = -z base).
  Isometry3 T_base_tcp = Isometry3::Identity();
  T_base_tcp.linear() = Mat3(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitY()));  // x -> -z
  T_base_tcp.translation() = Vec3(-0.45, -0.15, 0.05);
  EXPECT_TRUE(Reachable(T_base_tcp, T_flange_tcp, 0.10));
  // Grasp reachable, but a 1.5 m pre-grasp back-off leaves the workspace.
  T_base_tcp.translation() = Vec3(-0.45, -0.15, -0.2);
  EXPECT_TRUE(Reachable(T_base_tcp, T_flange_tcp, 0.0));
  EXPECT_FALSE(Reachable(T_base_tcp, T_flange_tcp, 1.5));
  T_base_tcp.translation() = Vec3(1.5, 0, 0);
  EXPECT_FALSE(Reachable(T_base_tcp, T_flange_tcp, 0.10));
}

}  // namespace
}  // namespace tongs::robot
