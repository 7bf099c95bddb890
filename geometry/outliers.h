// Statistical outlier removal (HCR'18 §3.1 "remove outliers"), PCL StatisticalOutlierRemoval
// semantics: for each point the mean distance to its mean_k nearest neighbours (itself
// excluded); a point is an outlier if that mean exceeds mu + stddev_mul * sigma over all points
// (sigma: sample standard deviation). kNN is exact (SpatialIndex), ties broken by index.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/deadline.h"
#include "geometry/exec.h"
#include "geometry/spatial_index.h"

namespace tongs {

struct OutlierConfig {
  bool enabled = true;       ///< run the filter
  int mean_k = 50;           ///< neighbours per point [] (PCL tutorial value)
  double stddev_mul = 1.0;   ///< threshold in standard deviations [] (PCL tutorial value)
  /// Grid cell of the kNN index [m]; speed only, not results. 15 mm: the grouped kernel's gathers
  /// (a row of 1 x 1 x 3 cells plus R around it) measured 5-10 % faster than at 10 mm, which
  /// suited the per-point path (bench/RESULTS_geometry.md).
  float index_cell_m = 0.015f;
  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("mean_k", mean_k);
    v("stddev_mul", stddev_mul);
    v("index_cell_m", index_cell_m);
  }
  void Validate(std::string_view prefix) const;
};

struct OutlierWorkspace {
  SpatialIndex index;
  std::vector<float> mean_dist;  ///< per point [m]
  std::vector<uint8_t> keep;
  void Reserve(std::size_t max_points);
};

/// Mean kNN distance of every point into ws.mean_dist (parallel, index-keyed slots). Points
/// with fewer than mean_k neighbours average over those they have (0 if none). Groups of nearby
/// points share one candidate gather and select their k nearest from it (AVX-512 where the CPU
/// has it, portable otherwise); exact, so the result equals the per-point path bit for bit.
/// Chunks that start after `deadline` are skipped (their slots are left as they were): a caller
/// that passes a deadline checks deadline.Expired() before using the result.
void MeanNeighbourDistances(const CloudView& cloud, const OutlierConfig& config, const Executor& exec,
                            OutlierWorkspace& ws, const Deadline& deadline = Deadline::Never());

/// The previous formulation (one hint-radius pass or best-first Knn per point), same results as
/// MeanNeighbourDistances; kept for tests and same-binary benchmarks.
void MeanNeighbourDistancesPerPoint(const CloudView& cloud, const OutlierConfig& config, const Executor& exec,
                                    OutlierWorkspace& ws);

/// Removes outliers from cloud (stable order); returns the number removed. If `deadline` passes
/// before the distances are complete, the cloud is left unchanged and 0 is returned.
std::size_t RemoveStatisticalOutliers(Cloud& cloud, const OutlierConfig& config, const Executor& exec,
                                      OutlierWorkspace& ws, const Deadline& deadline = Deadline::Never());

/// Serial brute-force reference of the keep mask (1 = inlier), for tests.
std::vector<uint8_t> StatisticalOutlierMaskReference(const CloudView& cloud, const OutlierConfig& config);

}  // namespace tongs
