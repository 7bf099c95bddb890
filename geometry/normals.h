// Surface normals and curvature from the local covariance (HCR'18 §3.1; GPD SPEC (b): PCL
// NormalEstimation, radius 0.03 m, oriented toward the viewpoint).
//
// For point p with neighbours N = {q : |q - p| <= radius_m} (p included): C = cov(N); the normal
// is C's eigenvector of the smallest eigenvalue, flipped so that n . (viewpoint - p) >= 0 with
// the point's own viewpoint (cloud.viewpoints[view_index]); curvature = l0 / (l0 + l1 + l2)
// (PCL's surface variation). Sums are in double relative to p (shift-invariant, no cancellation).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/deadline.h"
#include "geometry/exec.h"
#include "geometry/spatial_index.h"

#include <Eigen/Eigenvalues>

namespace tongs {

struct NormalsConfig {
  bool enabled = true;     ///< estimate normals and curvature
  float radius_m = 0.03f;  ///< neighbourhood radius [m]; GPD's normals_radius default (SPEC (b))
  int min_neighbors = 3;   ///< fewer neighbours (p included): no normal, point dropped []
  float index_cell_m = 0.0f;  ///< grid cell of the radius index [m]; 0 = radius_m / 2 (speed only)
  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("radius_m", radius_m);
    v("min_neighbors", min_neighbors);
    v("index_cell_m", index_cell_m);
  }
  void Validate(std::string_view prefix) const;
  float IndexCell() const { return index_cell_m > 0.0f ? index_cell_m : 0.5f * radius_m; }
};

/// Normal + curvature of one point from its neighbourhood (exposed for references and tests).
/// Returns false (normal zero) when fewer than min_neighbors neighbours.
template <class ForEachNeighbour>
bool EstimateNormalAt(const Vec3f& p, const Vec3f& viewpoint, int min_neighbors, ForEachNeighbour&& for_each,
                      Vec3f& normal, float& curvature);

/// Estimates normals of all points with `index` built over `cloud` (parallel, fixed grain).
/// ok[i] = 0 for points with too few neighbours (their normal is zero). Sets has_normals.
/// Returns the number of such points. Chunks that start after `deadline` are skipped: a caller
/// that passes a deadline checks deadline.Expired() before using the normals.
std::size_t EstimateNormals(Cloud& cloud, const NormalsConfig& config, const SpatialIndex& index,
                            const Executor& exec, std::vector<uint8_t>& ok,
                            const Deadline& deadline = Deadline::Never());

/// The per-point formulation (one ForEachInRadius per point): the same results as
/// EstimateNormals bit for bit, and its path on CPUs without AVX-512; kept for tests and
/// same-binary benchmarks.
std::size_t EstimateNormalsPerPoint(Cloud& cloud, const NormalsConfig& config, const SpatialIndex& index,
                                    const Executor& exec, std::vector<uint8_t>& ok,
                                    const Deadline& deadline = Deadline::Never());

/// Serial reference with brute-force neighbour search, into nx/ny/nz/curvature of `out`
/// (resized to cloud.size()).
void EstimateNormalsReference(const Cloud& cloud, const NormalsConfig& config, Cloud& out);

// ---------------------------------------------------------------------------------------------

/// The covariance of a neighbourhood from its shifted sums (see NormalFromSums).
inline Eigen::Matrix3d CovarianceFromSums(const double s[3], const double ss[6], int k) {
  const double inv = 1.0 / k;
  const double m[3] = {s[0] * inv, s[1] * inv, s[2] * inv};
  Eigen::Matrix3d C;
  C(0, 0) = ss[0] * inv - m[0] * m[0];
  C(0, 1) = C(1, 0) = ss[1] * inv - m[0] * m[1];
  C(0, 2) = C(2, 0) = ss[2] * inv - m[0] * m[2];
  C(1, 1) = ss[3] * inv - m[1] * m[1];
  C(1, 2) = C(2, 1) = ss[4] * inv - m[1] * m[2];
  C(2, 2) = ss[5] * inv - m[2] * m[2];
  return C;
}

/// Normal + curvature from the shifted sums of a neighbourhood of p: s = sum(q - p), ss = the six
/// second moments sum (dx dx, dx dy, dx dz, dy dy, dy dz, dz dz), k neighbours. Shared by every
/// path, so that equal sums give equal bits.
inline bool NormalFromSums(const Vec3f& p, const Vec3f& viewpoint, int min_neighbors, const double s[3],
                           const double ss[6], int k, Vec3f& normal, float& curvature) {
  if (k < min_neighbors || k == 0) {
    normal.setZero();
    curvature = 0.0f;
    return false;
  }
  const double px = p.x(), py = p.y(), pz = p.z();
  // The closed-form 3x3 solver (Cardano for the eigenvalues, cross products of the rows of
  // C - lambda I for the vectors) instead of the QR iterations: 18 % of the normals' time on
  // GPD-mode clouds (3 mm voxels, 3 cm radius). On the real clouds its normal and curvature
  // agree with the iterative solver's to float rounding (worst 5e-8 rad, 7e-9); every point
  // there has its smallest eigenvalue separated from the next, where the normal is well
  // defined (test Normals.DirectSolverAgreesWithIterative).
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(CovarianceFromSums(s, ss, k));  // eigenvalues ascending
  Eigen::Vector3d n = es.eigenvectors().col(0);
  const Eigen::Vector3d lam = es.eigenvalues().cwiseMax(0.0);
  const double sum = lam.sum();
  curvature = sum > 0.0 ? static_cast<float>(lam(0) / sum) : 0.0f;
  const Eigen::Vector3d to_view(viewpoint.x() - px, viewpoint.y() - py, viewpoint.z() - pz);
  if (n.dot(to_view) < 0.0) n = -n;
  normal = n.cast<float>();
  return true;
}

template <class ForEachNeighbour>
bool EstimateNormalAt(const Vec3f& p, const Vec3f& viewpoint, int min_neighbors, ForEachNeighbour&& for_each,
                      Vec3f& normal, float& curvature) {
  // One pass of shifted sums: neighbours lie within radius_m of p, so the shifted second
  // moments have no catastrophic cancellation in double.
  double s[3] = {0, 0, 0}, ss[6] = {0, 0, 0, 0, 0, 0};
  int k = 0;
  const double px = p.x(), py = p.y(), pz = p.z();
  for_each([&](float x, float y, float z) {
    const double dx = x - px, dy = y - py, dz = z - pz;
    s[0] += dx; s[1] += dy; s[2] += dz;
    ss[0] += dx * dx; ss[1] += dx * dy; ss[2] += dx * dz;
    ss[3] += dy * dy; ss[4] += dy * dz; ss[5] += dz * dz;
    ++k;
  });
  return NormalFromSums(p, viewpoint, min_neighbors, s, ss, k, normal, curvature);
}

}  // namespace tongs
