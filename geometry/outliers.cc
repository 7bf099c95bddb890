#include "geometry/outliers.h"

#include <algorithm>
#include <cmath>

#include "geometry/error.h"

namespace tongs {

void OutlierConfig::Validate(std::string_view p) const {
  TONGS_CHECK(mean_k >= 1 && mean_k <= 1024, p, "mean_k must be in [1, 1024], got ", mean_k);
  TONGS_CHECK(std::isfinite(stddev_mul) && stddev_mul >= 0.0, p, "stddev_mul must be >= 0, got ", stddev_mul);
  TONGS_CHECK(std::isfinite(index_cell_m) && index_cell_m > 0.0f, p, "index_cell_m must be > 0, got ", index_cell_m);
}

void OutlierWorkspace::Reserve(std::size_t n) {
  mean_dist.reserve(n);
  keep.reserve(n);
}

namespace {
constexpr std::size_t kGrain = 256;
constexpr int kMaxK = 1024;

// Threshold from the per-point means, PCL's formula, serial in index order (fixed order).
double Threshold(const float* mean, std::size_t n, double mul) {
  double sum = 0, sq = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sum += mean[i];
    sq += static_cast<double>(mean[i]) * mean[i];
  }
  const double mu = sum / static_cast<double>(n);
  const double var = n > 1 ? (sq - sum * sum / static_cast<double>(n)) / static_cast<double>(n - 1) : 0.0;
  return mu + mul * std::sqrt(std::max(var, 0.0));
}

float MeanOfSqrt(const float* d2, std::size_t count) {
  // d2[0] is the point itself (distance 0, smallest index among duplicates is not guaranteed to
  // be the point, but its distance is 0 either way): average over the k after it.
  if (count <= 1) return 0.0f;
  double s = 0;
  for (std::size_t j = 1; j < count; ++j) s += std::sqrt(static_cast<double>(d2[j]));
  return static_cast<float>(s / static_cast<double>(count - 1));
}
}  // namespace

void MeanNeighbourDistances(const CloudView& c, const OutlierConfig& cfg, const Executor& exec, OutlierWorkspace& ws) {
  const std::size_t n = c.n;
  ws.mean_dist.resize(n);
  if (n == 0) return;
  ws.index.Build(c, cfg.index_cell_m);
  const int k = std::min(cfg.mean_k, kMaxK) + 1;  // + the point itself
  exec.ForEach(n, kGrain, [&](std::size_t b, std::size_t e) {
    // Stack scratch: no allocation inside tasks.
    uint32_t idx[kMaxK + 1];
    float d2[kMaxK + 1];
    uint64_t heap[kMaxK + 1];
    const std::size_t kk = static_cast<std::size_t>(k);
    float hint = 0.0f;  // previous point's k-th distance (+25 %): neighbours in index order are near
    for (std::size_t i = b; i < e; ++i) {
      const std::size_t got = ws.index.Knn(Vec3f(c.x[i], c.y[i], c.z[i]), std::span<uint32_t>(idx, kk),
                                           std::span<float>(d2, kk), std::span<uint64_t>(heap, kk), hint);
      ws.mean_dist[i] = MeanOfSqrt(d2, got);
      hint = got == kk ? 1.25f * std::sqrt(d2[got - 1]) : 0.0f;
    }
  });
}

std::size_t RemoveStatisticalOutliers(Cloud& cloud, const OutlierConfig& cfg, const Executor& exec,
                                      OutlierWorkspace& ws) {
  const std::size_t n = cloud.size();
  if (n < 2) return 0;
  MeanNeighbourDistances(cloud.view(), cfg, exec, ws);
  const double thr = Threshold(ws.mean_dist.data(), n, cfg.stddev_mul);
  ws.keep.resize(n);
  std::size_t removed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    ws.keep[i] = static_cast<double>(ws.mean_dist[i]) <= thr;
    removed += !ws.keep[i];
  }
  if (removed) cloud.Compact(ws.keep);
  return removed;
}

std::vector<uint8_t> StatisticalOutlierMaskReference(const CloudView& c, const OutlierConfig& cfg) {
  const std::size_t n = c.n;
  std::vector<uint8_t> keep(n, 1);
  if (n < 2) return keep;
  std::vector<float> mean(n);
  std::vector<uint32_t> nb;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3f q(c.x[i], c.y[i], c.z[i]);
    KnnBruteForce(c, q, cfg.mean_k + 1, nb);
    std::vector<float> d2;
    for (uint32_t j : nb) d2.push_back(SquaredDistance(c.x[j], c.y[j], c.z[j], q.x(), q.y(), q.z()));
    mean[i] = MeanOfSqrt(d2.data(), d2.size());
  }
  const double thr = Threshold(mean.data(), n, cfg.stddev_mul);
  for (std::size_t i = 0; i < n; ++i) keep[i] = static_cast<double>(mean[i]) <= thr;
  return keep;
}

}  // namespace tongs
