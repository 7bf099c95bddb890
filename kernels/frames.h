// Local reference frames and hand orientations (GPD SPEC (a), (b); HCR'18 §3.2.2).
//
// LRF of a sample (GPD frame_estimator.cpp / local_frame.cpp): M = sum over the neighbours within
// nn_radius of n n^T, using the neighbours' surface NORMALS (not positions), not mean-centred.
// Eigen-decomposition (double): curvature axis a = eigenvector of the smallest eigenvalue, normal
// n = eigenvector of the largest, flipped to agree with the summed normals, binormal b = a x n.
// F = [n b a] (columns).
//
// Hand rotation: R = F Ry(pi) Ry(phi) Rz(theta). phi = 0 is GPD's 2D grid exactly (the same
// Eigen products, so the frames agree to the last bits); phi != 0 is the added dimension of the
// 3D grid (§3.2.2): a tilt about the LRF binormal applied before the rotation about the hand axis,
// so that all theta of one phi share the hand axis (one hand-slab crop per phi).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "geometry/types.h"

namespace tongs {

struct FrameConfig {
  double nn_radius_m = 0.01;  ///< LRF neighbourhood radius (GPD cfg nn_radius) [m]

  template <class V>
  void VisitFields(V& v) {
    v("nn_radius_m", nn_radius_m);
  }
  void Validate(std::string_view prefix) const;
};

/// LRF from the normals of the neighbours idx[0..k) (order matters only in the last bits; callers
/// pass ascending indices). Returns false when k == 0 or the summed normal is zero.
bool EstimateLocalFrame(const float* nx, const float* ny, const float* nz, const uint32_t* idx, std::size_t k,
                        Mat3& F);

/// R = F * Ry(pi) * Ry(phi) * Rz(theta) (Ry(phi) omitted when phi == 0, as in GPD).
Mat3 HandRotation(const Mat3& F, double theta_rad, double phi_rad);

/// The angle-only factors of HandRotation, computed once per grid cell instead of once per
/// sample and cell (the sin/cos were ~3 % of candidate generation). HandRotation(F, factors)
/// is HandRotation(F, theta, phi) bit for bit (it is its implementation).
struct HandRotationFactors {
  Mat3 ry_pi, ry, rz;
  bool tilted = false;  ///< phi != 0
};
HandRotationFactors MakeHandRotationFactors(double theta_rad, double phi_rad);
Mat3 HandRotation(const Mat3& F, const HandRotationFactors& f);

}  // namespace tongs
