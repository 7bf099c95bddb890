// Projection of candidates that approach from below (HCR'18 §3.2.3).
//
// A hand whose approach makes less than 90 deg with the support normal (approach . n_up > 0: the
// hand would move upward, coming from under the table) gets its approach projected onto the
// support plane, a' = normalise(a - (a . n) n); the frame is re-orthonormalised keeping the
// closing direction as close as possible (b' = normalise(b - (b . a') a'), axis = a' x b'), and the
// candidate is collision-checked again in the new frame (kernels/candidates.cc).
#pragma once

#include <string_view>

#include "geometry/types.h"

namespace tongs {

struct ProjectionConfig {
  bool enabled = false;          ///< GPD: off; HCR'18 §3.2.3: on
  double min_norm = 1e-3;        ///< |a - (a.n)n| below this (approach ~ straight up): no projection,
                                 ///< the candidate is dropped as infeasible []

  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("min_norm", min_norm);
  }
  void Validate(std::string_view prefix) const;
};

/// True when R's approach (column 0) points up the support normal (approach . n_up > 0).
bool ApproachesFromBelow(const Mat3& R, const Vec3& n_up);

/// Projects R's approach onto the plane orthogonal to n_up and re-orthonormalises (see above).
/// Returns false (R unchanged) when the projected approach is shorter than min_norm.
bool ProjectApproach(const Vec3& n_up, double min_norm, Mat3& R);

}  // namespace tongs
