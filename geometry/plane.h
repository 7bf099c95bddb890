// Support plane by RANSAC (HCR'18 §3.1: "this last step removes the support surface"; the
// plane's normal is kept for the projection of approaches from below, §3.2.3).
//
// Hypothesis t (t < iterations) is the plane through three points drawn with the counter-based
// RNG, RandomBelow(n, seed, t, 0..2), so the result does not depend on thread count. Each
// hypothesis is scored on a fixed-stride subset of at most max_score_points points; the best
// (most inliers, lowest t on ties) is refined by least squares on its inliers over the whole
// cloud (centroid + smallest eigenvector of the covariance, double, fixed-order reduction), and
// the inliers are recounted. The normal is oriented toward the viewpoint (camera side = "up").
// Only hypotheses with the scene on their camera side count (max_below_fraction), so the face
// of an isolated object is not mistaken for a support.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/exec.h"
#include "geometry/types.h"

namespace tongs {

struct PlaneConfig {
  bool enabled = true;              ///< find (and remove) the support plane
  float inlier_distance_m = 0.01f;  ///< RANSAC inlier band half-width [m] (Kinect noise at ~1 m)
  int iterations = 256;             ///< hypotheses []; 256 finds a plane holding >= 25 % of points with p > 1 - 1e-7
  int max_score_points = 20000;     ///< points used to score a hypothesis [] (subset, fixed stride)
  float min_inlier_fraction = 0.1f;  ///< found only if this share of points are inliers []
  /// A support has the scene on its camera side: a hypothesis with more than this share of its
  /// non-inlier points below it (farther than inlier_distance_m) is rejected. Rejects the faces
  /// of an isolated object (its body lies behind them) and keeps a table with a little floor.
  float max_below_fraction = 0.1f;
  bool remove = true;               ///< remove the plane's points from the cloud
  float remove_margin_m = 0.01f;    ///< remove points closer than this to the plane [m]
  bool remove_below = true;         ///< also remove everything below the plane (floor, table legs) []
  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("inlier_distance_m", inlier_distance_m);
    v("iterations", iterations);
    v("max_score_points", max_score_points);
    v("min_inlier_fraction", min_inlier_fraction);
    v("max_below_fraction", max_below_fraction);
    v("remove", remove);
    v("remove_margin_m", remove_margin_m);
    v("remove_below", remove_below);
  }
  void Validate(std::string_view prefix) const;
};

/// A plane {p : normal . p = offset_m}, normal unit and pointing toward the camera (away from
/// the support): SignedDistance > 0 on the objects' side.
struct PlaneFit {
  bool found = false;
  Vec3f normal{0.0f, 0.0f, 1.0f};  ///< unit, base frame
  float offset_m = 0.0f;           ///< [m]
  std::size_t inliers = 0;         ///< points within inlier_distance_m of the refined plane
  std::size_t below = 0;           ///< points farther than inlier_distance_m below it
  float SignedDistance(float x, float y, float z) const {
    return normal.x() * x + normal.y() * y + normal.z() * z - offset_m;
  }
};

struct PlaneWorkspace {
  std::vector<uint32_t> score;  ///< inliers per hypothesis
  std::vector<double> partial;  ///< per-chunk sums of the refinement
  std::vector<float> subset;    ///< scoring subset, x | y | z columns (3 max_score_points)
  void Reserve(const PlaneConfig& config, std::size_t max_points);
};

/// Fits the support plane. viewpoint: the camera origin (base frame) the normal points to.
PlaneFit FitPlaneRansac(const CloudView& cloud, const Vec3f& viewpoint, const PlaneConfig& config, uint64_t seed,
                        const Executor& exec, PlaneWorkspace& ws);

/// Serial reference: the same hypotheses, scoring and refinement without the executor.
PlaneFit FitPlaneRansacReference(const CloudView& cloud, const Vec3f& viewpoint, const PlaneConfig& config,
                                 uint64_t seed);

/// Marks keep[i] = 0 for points within remove_margin_m of the plane (and below it when
/// remove_below); returns the number marked. No-op (returns 0) when !plane.found.
std::size_t MarkPlanePoints(const CloudView& cloud, const PlaneFit& plane, const PlaneConfig& config,
                            const Executor& exec, std::vector<uint8_t>& keep);

}  // namespace tongs
