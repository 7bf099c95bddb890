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
  Dyn3 M = Dyn3::Zero(3, 3);
  Vec3 sum = Vec3::Zero();
  for (std::size_t q = 0; q < k; ++q) {
    const uint32_t i = idx[q];
    const Vec3 n(nx[i], ny[i], nz[i]);
    M.noalias() += n * n.transpose();
    sum += n;
  }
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

Mat3 HandRotation(const Mat3& F, double theta_rad, double phi_rad) {
  const Mat3 ry_pi = Eigen::AngleAxisd(3.14159265358979323846, Vec3::UnitY()).toRotationMatrix();
  const Mat3 rz = Eigen::AngleAxisd(theta_rad, Vec3::UnitZ()).toRotationMatrix();
  if (phi_rad == 0.0) {
    const Mat3 base = F * ry_pi;
    return base * rz;
  }
  const Mat3 ry = Eigen::AngleAxisd(phi_rad, Vec3::UnitY()).toRotationMatrix();
  const Mat3 base = (F * ry_pi) * ry;
  return base * rz;
}

}  // namespace tongs
