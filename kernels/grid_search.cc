#include "kernels/grid_search.h"

#include <cmath>

#include "geometry/error.h"

namespace tongs {

void GridSearchConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(num_orientations >= 1 && num_orientations <= 256, prefix,
              "num_orientations must be in [1, 256], got ", num_orientations);
  TONGS_CHECK(num_finger_placements >= 1 && num_finger_placements <= 32, prefix,
              "num_finger_placements must be in [1, 32], got ", num_finger_placements);
  TONGS_CHECK(num_y_rotations >= 1 && num_y_rotations <= 64, prefix, "num_y_rotations must be in [1, 64], got ",
              num_y_rotations);
  TONGS_CHECK(y_range_rad >= 0 && y_range_rad <= 1.5707963267948966, prefix,
              "y_range_rad must be in [0, pi/2], got ", y_range_rad);
}

double GridTheta(const GridSearchConfig& config, int i) {
  // Eigen LinSpaced(n + 1, -pi/2, pi/2): low + i * step, step = (high - low) / n.
  const double lo = -3.14159265358979323846 / 2.0, hi = 3.14159265358979323846 / 2.0;
  const double step = (hi - lo) / static_cast<double>(config.num_orientations);
  return lo + static_cast<double>(i) * step;
}

double GridPhi(const GridSearchConfig& config, int k) {
  const int n = config.num_y_rotations;
  if (n <= 1) return 0.0;
  if (2 * k == n - 1) return 0.0;
  const double r = config.y_range_rad;
  return -r + static_cast<double>(k) * (2.0 * r / static_cast<double>(n - 1));
}

}  // namespace tongs
