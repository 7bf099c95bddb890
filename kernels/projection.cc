#include "kernels/projection.h"

#include <cmath>

#include "geometry/error.h"

namespace tongs {

void ProjectionConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(min_norm > 0 && min_norm < 1, prefix, "min_norm must be in (0, 1), got ", min_norm);
}

bool ApproachesFromBelow(const Mat3& R, const Vec3& n_up) { return R.col(0).dot(n_up) > 0.0; }

bool ProjectApproach(const Vec3& n_up, double min_norm, Mat3& R) {
  // HCR'18 §3.2.3: align the approach with the support surface.
  const Vec3 a = R.col(0) - R.col(0).dot(n_up) * n_up;
  const double na = a.norm();
  if (!(na >= min_norm)) return false;
  const Vec3 ap = a / na;
  Vec3 b = R.col(1) - R.col(1).dot(ap) * ap;
  double nb = b.norm();
  if (!(nb >= min_norm)) {  // closing direction was along the new approach: use the old axis
    b = ap.cross(R.col(2).normalized()).normalized();
    b = b - b.dot(ap) * ap;
    nb = b.norm();
    if (!(nb >= min_norm)) return false;
  }
  const Vec3 bp = b / nb;
  R.col(0) = ap;
  R.col(1) = bp;
  R.col(2) = ap.cross(bp);
  return true;
}

}  // namespace tongs
