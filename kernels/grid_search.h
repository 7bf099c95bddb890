// Grid search over hand orientations and finger placements (GPD SPEC (b); HCR'18 §3.2.2).
//
// GPD's 2D grid: num_orientations rotations theta about the hand axis (theta = -pi/2 + i pi/n,
// i < n, the +pi/2 end excluded) x num_finger_placements placements along the binormal; one
// candidate per orientation (the "middle" feasible placement). HCR'18's 3D grid adds
// num_y_rotations tilts phi about the LRF binormal (frames.h): phi linearly spaced on
// [-y_range_rad, +y_range_rad] (0 when num_y_rotations == 1).
//
// Default of the 3D grid (improved preset): 5 tilts over +-pi/4, i.e. 22.5 deg spacing, the same
// as GPD's theta spacing (an isotropic grid), symmetric and including phi = 0 so that the 3D grid
// contains every GPD orientation. +-45 deg covers approach directions between the surface normal
// and the curvature axis; beyond that the fingers close across the curvature axis at grazing
// angles, where the single-view cloud rarely supports a grasp. 5 x 8 = 40 orientations per
// sample: 1,000 samples take ~20 ms on 2 cores of the AVX-512 host, ~40 ms on the AVX2 Zen 3,
// 2-4x issue 3's 10 ms budget (bench/RESULTS_kernels_candidates.md).
#pragma once

#include <cstddef>
#include <string_view>

namespace tongs {

struct GridSearchConfig {
  int num_orientations = 8;        ///< rotations about the hand axis (GPD cfg num_orientations) []
  int num_finger_placements = 10;  ///< placements along the binormal (GPD num_finger_placements) []
  int num_y_rotations = 1;         ///< tilts about the binormal: 1 = GPD's 2D grid, 5 = 3D default []
  double y_range_rad = 0.7853981633974483;  ///< tilts span [-range, +range] (pi/4, see above) [rad]

  int num_cells() const { return num_y_rotations * num_orientations; }  ///< orientations per sample

  template <class V>
  void VisitFields(V& v) {
    v("num_orientations", num_orientations);
    v("num_finger_placements", num_finger_placements);
    v("num_y_rotations", num_y_rotations);
    v("y_range_rad", y_range_rad);
  }
  void Validate(std::string_view prefix) const;
};

/// theta of orientation i: -pi/2 + i * pi / num_orientations (GPD: LinSpaced(n + 1, -pi/2, pi/2)).
double GridTheta(const GridSearchConfig& config, int i);
/// phi of tilt k: linear on [-y_range, y_range]; exactly 0 for the middle one of an odd count.
double GridPhi(const GridSearchConfig& config, int k);

}  // namespace tongs
