#include "kernels/frames.h"

#include <Eigen/Eigenvalues>
#include <cmath>

#include "geometry/error.h"

namespace tongs {

void FrameConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(nn_radius_m > 0 && std::isfinite(nn_radius_m), prefix, "nn_radius_m must be > 0, got ", nn_radius_m);
}

bool EstimateLocalFrame(const float* nx, const float* ny, const float* nz, const uint32_t* idx, std::size_t k,
                        Mat3& F) {
  if (k == 0) return false;
  // GPD local_frame.cpp: M = N N^T over the neighbours' normals (double), then a dynamic-size
  // SelfAdjointEigenSolver. A dynamic matrix with a fixed maximum of 3x3 takes the same solver
  // path as GPD's MatrixXd (Eigen special-cases only compile-time 3x3) without heap allocation;
  // the path decides the eigenvectors' signs, i.e. which way the curvature axis points.
  using Dyn3 = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3>;
  // Accumulated in scalars: the same additions in the same order as Eigen's M += n n^T on the
  // dynamic matrix (M(r, c) += n_c n_r per element; products commute exactly), without its
  // dynamic-size loops (~40 % of this function). M(r, c) and M(c, r) receive the same products
  // in the same order, so the upper triangle is accumulated and mirrored.
  double m[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  double s0 = 0, s1 = 0, s2 = 0;
  for (std::size_t q = 0; q < k; ++q) {
    const uint32_t i = idx[q];
    const double n[3] = {nx[i], ny[i], nz[i]};
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r <= c; ++r) m[r][c] += n[c] * n[r];
    s0 += n[0];
    s1 += n[1];
    s2 += n[2];
  }
  m[1][0] = m[0][1];
  m[2][0] = m[0][2];
  m[2][1] = m[1][2];
  Dyn3 M(3, 3);
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) M(r, c) = m[r][c];
  const Vec3 sum(s0, s1, s2);
  const double norm = sum.norm();
  if (!(norm > 0) || !M.allFinite()) return false;
  Eigen::SelfAdjointEigenSolver<Dyn3> es(M);
  if (es.info() != Eigen::Success) return false;
  Eigen::Index imin = 0, imax = 0;
  es.eigenvalues().minCoeff(&imin);
  es.eigenvalues().maxCoeff(&imax);
  const Vec3 axis = es.eigenvectors().col(imin);
  Vec3 normal = es.eigenvectors().col(imax);
  if (normal.dot(sum / norm) < 0) normal = -normal;
  F.col(0) = normal;
  F.col(1) = axis.cross(normal);
  F.col(2) = axis;
  return true;
}

HandRotationFactors MakeHandRotationFactors(double theta_rad, double phi_rad) {
  HandRotationFactors f;
  f.ry_pi = Eigen::AngleAxisd(3.14159265358979323846, Vec3::UnitY()).toRotationMatrix();
  f.rz = Eigen::AngleAxisd(theta_rad, Vec3::UnitZ()).toRotationMatrix();
  f.tilted = phi_rad != 0.0;
  f.ry = f.tilted ? Eigen::AngleAxisd(phi_rad, Vec3::UnitY()).toRotationMatrix() : Mat3::Identity();
  return f;
}

Mat3 HandRotation(const Mat3& F, const HandRotationFactors& f) {
  if (!f.tilted) {
    const Mat3 base = F * f.ry_pi;
    return base * f.rz;
  }
  const Mat3 base = (F * f.ry_pi) * f.ry;
  return base * f.rz;
}

Mat3 HandRotation(const Mat3& F, double theta_rad, double phi_rad) {
  return HandRotation(F, MakeHandRotationFactors(theta_rad, phi_rad));
}

}  // namespace tongs
