// UR5 FK / closed-form IK. Derivation (raw DH frames, robot-protocols §11.4):
//   z1 = (sin q1, -cos q1, 0) is the common axis of joints 2, 3, 4, and the wrist-2 centre
//   p5 = p - d6 z6 lies d4 along it:  p5 . z1 = d4                      -> q1 (2 branches)
//   expressed in the flange frame z1 = (s5 c6, -s5 s6, c5), so  p . z1 = d4 + d6 c5   -> q5 (2)
//   and  x6 . z1 = s5 c6,  y6 . z1 = -s5 s6                             -> q6
//   T14 = T01^-1 T06 T56^-1 T45^-1 is the planar 3R chain with origin
//   (a2 c2 + a3 c23, a2 s2 + a3 s23, d4) and x axis at angle q2 + q3 + q4 -> q3 (2), q2, q4.
#include "robot/kinematics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tongs::robot {
namespace {

constexpr double kAlpha[6] = {M_PI / 2, 0, 0, M_PI / 2, -M_PI / 2, 0};

/// One standard DH link: Rz(theta) Tz(d) Tx(a) Rx(alpha).
Isometry3 DhLink(double theta, double d, double a, double alpha) {
  const double ct = std::cos(theta), st = std::sin(theta);
  const double ca = std::cos(alpha), sa = std::sin(alpha);
  Isometry3 T = Isometry3::Identity();
  T.matrix() << ct, -st * ca, st * sa, a * ct,  //
      st, ct * ca, -ct * sa, a * st,              //
      0, sa, ca, d,                               //
      0, 0, 0, 1;
  return T;
}

double Wrap(double a) {
  // to (-pi, pi]
  a = std::remainder(a, 2 * M_PI);
  if (a <= -M_PI) a += 2 * M_PI;
  return a;
}

}  // namespace

void DhParams::Validate(std::string_view prefix) const {
  for (double v : {d1, a2, a3, d4, d5, d6})
    TONGS_CHECK(std::isfinite(v) && std::abs(v) < 10.0, prefix, "DH parameters must be finite and < 10 m, got ", v);
  TONGS_CHECK(std::abs(a2) > 1e-6 && std::abs(a3) > 1e-6, prefix, "a2_m and a3_m must be non-zero, got ", a2, ", ", a3);
  TONGS_CHECK(std::abs(d6) > 1e-6, prefix, "d6_m must be non-zero, got ", d6);
}

bool JointLimits::Contains(const Joints& q) const {
  for (int j = 0; j < 6; ++j)
    if (!(q[j] >= lower[j] && q[j] <= upper[j])) return false;
  return true;
}

Isometry3 ForwardKinematics(const Joints& q, const DhParams& dh) {
  const double d[6] = {dh.d1, 0, 0, dh.d4, dh.d5, dh.d6};
  const double a[6] = {0, dh.a2, dh.a3, 0, 0, 0};
  Isometry3 T = Isometry3::Identity();
  for (int i = 0; i < 6; ++i) T = T * DhLink(q[i], d[i], a[i], kAlpha[i]);
  return T;
}

size_t InverseKinematics(const Isometry3& T, std::array<Joints, 8>& sols, const DhParams& dh,
                         double q6_desired) {
  const Mat3 R = T.linear();
  const Vec3 p = T.translation();
  if (!T.matrix().allFinite()) return 0;
  const Vec3 p5 = p - dh.d6 * R.col(2);
  const double r = std::hypot(p5.x(), p5.y());
  if (r < std::abs(dh.d4) || r < 1e-12) return 0;  // wrist centre inside the d4 cylinder
  const double phi = std::atan2(p5.y(), p5.x());
  const double beta = std::acos(dh.d4 / r);
  size_t n = 0;
  for (int s1 : {1, -1}) {
    const double q1 = phi + M_PI / 2 + s1 * beta;
    const double s_1 = std::sin(q1), c_1 = std::cos(q1);
    double c5 = (p.x() * s_1 - p.y() * c_1 - dh.d4) / dh.d6;
    if (std::abs(c5) > 1.0 + 1e-12) continue;
    c5 = std::clamp(c5, -1.0, 1.0);
    for (int s5 : {1, -1}) {
      const double q5 = s5 * std::acos(c5);
      const double sin5 = std::sin(q5);
      double q6 = q6_desired;
      if (std::abs(sin5) > 1e-12) {
        const double x_z1 = R(0, 0) * s_1 - R(1, 0) * c_1;  // x6 . z1 = s5 c6
        const double y_z1 = R(0, 1) * s_1 - R(1, 1) * c_1;  // y6 . z1 = -s5 s6
        q6 = std::atan2(-y_z1 / sin5, x_z1 / sin5);
      }
      // Strip the base and wrist links: T14 = T01^-1 T06 T56^-1 T45^-1.
      const Isometry3 T01 = DhLink(q1, dh.d1, 0, kAlpha[0]);
      const Isometry3 T45 = DhLink(q5, dh.d5, 0, kAlpha[4]);
      const Isometry3 T56 = DhLink(q6, dh.d6, 0, kAlpha[5]);
      const Isometry3 T14 = T01.inverse(Eigen::Isometry) * T * T56.inverse(Eigen::Isometry) *
                            T45.inverse(Eigen::Isometry);
      const double px = T14(0, 3), py = T14(1, 3);
      double c3 = (px * px + py * py - dh.a2 * dh.a2 - dh.a3 * dh.a3) / (2 * dh.a2 * dh.a3);
      if (std::abs(c3) > 1.0 + 1e-12) continue;
      c3 = std::clamp(c3, -1.0, 1.0);
      const double q234 = std::atan2(T14(1, 0), T14(0, 0));
      for (int s3 : {1, -1}) {
        const double q3 = s3 * std::acos(c3);
        const double q2 =
            std::atan2(py, px) - std::atan2(dh.a3 * std::sin(q3), dh.a2 + dh.a3 * std::cos(q3));
        const double q4 = q234 - q2 - q3;
        sols[n++] = {Wrap(q1), Wrap(q2), Wrap(q3), Wrap(q4), Wrap(q5), Wrap(q6)};
      }
    }
  }
  return n;
}

std::optional<Joints> InverseKinematicsNearest(const Isometry3& T, const Joints& q_current,
                                               const IkOptions& o) {
  std::array<Joints, 8> sols;
  const size_t n = InverseKinematics(T, sols, o.dh, q_current[5]);
  std::optional<Joints> best;
  double best_cost = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) {
    Joints q = sols[i];
    if (std::abs(std::sin(q[4])) < o.min_sin_q5 || std::abs(std::sin(q[2])) < o.min_sin_q3)
      continue;
    bool ok = true;
    double cost = 0;
    for (int j = 0; j < 6 && ok; ++j) {
      // The 2 pi equivalent closest to the current joint, else the nearest one inside limits.
      double v = q_current[j] + Wrap(q[j] - q_current[j]);
      if (v > o.limits.upper[j]) v -= 2 * M_PI;
      if (v < o.limits.lower[j]) v += 2 * M_PI;
      ok = v >= o.limits.lower[j] && v <= o.limits.upper[j];
      q[j] = v;
      cost += o.weights[j] * std::abs(v - q_current[j]);
    }
    if (!ok) continue;
    const Isometry3 check = ForwardKinematics(q, o.dh);
    if ((check.translation() - T.translation()).norm() > o.fk_tolerance_m ||
        (check.linear() - T.linear()).norm() > o.fk_tolerance_m)
      continue;
    if (cost < best_cost) {
      best_cost = cost;
      best = q;
    }
  }
  return best;
}

bool Reachable(const Isometry3& T_base_tcp, const Isometry3& T_flange_tcp,
               double pregrasp_distance_m, const IkOptions& options) {
  const Isometry3 T_tcp_flange = T_flange_tcp.inverse(Eigen::Isometry);
  const Isometry3 T_base_flange = T_base_tcp * T_tcp_flange;
  const Isometry3 T_base_pre =
      T_base_tcp * Eigen::Translation<Scalar, 3>(-pregrasp_distance_m, 0, 0) * T_tcp_flange;
  const Joints zero{};
  auto grasp = InverseKinematicsNearest(T_base_flange, zero, options);
  if (!grasp) return false;
  return InverseKinematicsNearest(T_base_pre, *grasp, options).has_value();
}

}  // namespace tongs::robot
