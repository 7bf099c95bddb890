// GPD's antipodal label of a grasp (SPEC (f), antipodal.cpp), used for training labels only.
//
// Over the closing-region points in the hand frame (x approach, y binormal, z axis; normals in the
// hand frame): left-viable = -n_y > cos(friction) and y < min_y + extremal; right-viable =
// n_y > cos(friction) and y > max_y - extremal (strict). Any viable point -> HALF; both sides ->
// overlap box of the two viable sets in (x, z); both sides' counts inside it (inclusive) >=
// min_viable -> FULL.
//
// GPD defect (SPEC NOTE 1): GPD's hand-slab crop pads the point list with copies of the sample,
// which count here when the sample lies strictly inside the closing region. tongs follows GPD's
// intended behaviour (no copies); `sample_copies` > 0 reproduces the defect, for the conformance
// test that measures what it changes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace tongs {

struct AntipodalConfig {
  double friction_angle_deg = 20.0;  ///< friction cone half-angle (GPD cfg friction_coeff, an angle) [deg]
  int min_viable = 6;                ///< viable points per side for FULL (GPD cfg min_viable) []
  double extremal_m = 0.003;         ///< band at each closing-region edge (hard-coded in GPD) [m]

  template <class V>
  void VisitFields(V& v) {
    v("friction_angle_deg", friction_angle_deg);
    v("min_viable", min_viable);
    v("extremal_m", extremal_m);
  }
  void Validate(std::string_view prefix) const;
};

enum class AntipodalLabel : uint8_t { kNone = 0, kHalf = 1, kFull = 2 };

/// Label of n closing-region points (hand frame). (sx, sy, sz, snx, sny, snz): the sample's
/// hand-frame position (the origin) and normal, counted `sample_copies` extra times (defect
/// emulation; 0 in tongs).
AntipodalLabel AntipodalGrasp(const AntipodalConfig& config, const float* x, const float* y, const float* z,
                              const float* nx, const float* ny, const float* nz, std::size_t n,
                              std::size_t sample_copies = 0, const float* sample_normal_hand = nullptr);

}  // namespace tongs
