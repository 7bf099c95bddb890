#include "kernels/antipodal.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/error.h"

namespace tongs {

void AntipodalConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(friction_angle_deg > 0 && friction_angle_deg < 90, prefix,
              "friction_angle_deg must be in (0, 90), got ", friction_angle_deg);
  TONGS_CHECK(min_viable >= 1, prefix, "min_viable must be >= 1, got ", min_viable);
  TONGS_CHECK(extremal_m >= 0 && std::isfinite(extremal_m), prefix, "extremal_m must be >= 0, got ", extremal_m);
}

AntipodalLabel AntipodalGrasp(const AntipodalConfig& config, const float* x, const float* y, const float* z,
                              const float* nx, const float* ny, const float* nz, std::size_t n,
                              std::size_t sample_copies, const float* sample_normal_hand) {
  (void)nx;
  (void)nz;
  const std::size_t total = n + (sample_normal_hand ? sample_copies : 0);
  if (total == 0) return AntipodalLabel::kNone;
  // Point q of the list: the n given ones, then the copies of the sample (origin, its normal).
  auto px = [&](std::size_t q) { return q < n ? x[q] : 0.0f; };
  auto py = [&](std::size_t q) { return q < n ? y[q] : 0.0f; };
  auto pz = [&](std::size_t q) { return q < n ? z[q] : 0.0f; };
  auto pny = [&](std::size_t q) { return q < n ? ny[q] : sample_normal_hand[1]; };
  const double cos_f = std::cos(config.friction_angle_deg * 3.14159265358979323846 / 180.0);
  const double ext = config.extremal_m;
  double min_y = std::numeric_limits<double>::infinity(), max_y = -min_y;
  for (std::size_t q = 0; q < total; ++q) {
    min_y = std::min(min_y, static_cast<double>(py(q)));
    max_y = std::max(max_y, static_cast<double>(py(q)));
  }
  // Viable: extremal along the closing axis with the normal inside the friction cone of the
  // finger pushing on it (GPD antipodal.cpp: l = (0,-1,0), r = (0,1,0)).
  std::size_t nl = 0, nr = 0;
  double lx0 = 1e30, lx1 = -1e30, lz0 = 1e30, lz1 = -1e30, rx0 = 1e30, rx1 = -1e30, rz0 = 1e30, rz1 = -1e30;
  auto left = [&](std::size_t q) { return py(q) < min_y + ext && -static_cast<double>(pny(q)) > cos_f; };
  auto right = [&](std::size_t q) { return py(q) > max_y - ext && static_cast<double>(pny(q)) > cos_f; };
  for (std::size_t q = 0; q < total; ++q) {
    if (left(q)) {
      ++nl;
      lx0 = std::min(lx0, double(px(q))); lx1 = std::max(lx1, double(px(q)));
      lz0 = std::min(lz0, double(pz(q))); lz1 = std::max(lz1, double(pz(q)));
    }
    if (right(q)) {
      ++nr;
      rx0 = std::min(rx0, double(px(q))); rx1 = std::max(rx1, double(px(q)));
      rz0 = std::min(rz0, double(pz(q))); rz1 = std::max(rz1, double(pz(q)));
    }
  }
  if (nl == 0 && nr == 0) return AntipodalLabel::kNone;
  if (nl == 0 || nr == 0) return AntipodalLabel::kHalf;
  // Overlap box of the two viable sets in (approach, axis); count each side inside (inclusive).
  const double bx = std::max(lx0, rx0), tx = std::min(lx1, rx1);
  const double bz = std::max(lz0, rz0), tz = std::min(lz1, rz1);
  auto inside = [&](std::size_t q) {
    const double a = px(q), c = pz(q);
    return a >= bx && a <= tx && c >= bz && c <= tz;
  };
  std::size_t cl = 0, cr = 0;
  for (std::size_t q = 0; q < total; ++q) {
    if (left(q) && inside(q)) ++cl;
    if (right(q) && inside(q)) ++cr;
  }
  const std::size_t mv = static_cast<std::size_t>(config.min_viable);
  return (cl >= mv && cr >= mv) ? AntipodalLabel::kFull : AntipodalLabel::kHalf;
}

}  // namespace tongs
