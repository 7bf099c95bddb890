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

// Order-independent mean of sqrt(d2) over the neighbours: each distance is rounded once to a
// fixed-point integer (2^-32 m, far below float resolution at a metre) and summed exactly in
// int64, so the result does not depend on the order the neighbours are visited in. The fast path
// can then select the k nearest with nth_element (no sort) and still match the serial
// brute-force reference bit for bit. Distances are clamped to kMaxDist (51 x 1e6 m x 2^32 fits
// int64); beyond that a point is an outlier under any threshold anyway.
constexpr double kFixScale = 4294967296.0;  // 2^32 per metre
constexpr double kMaxDist = 1e6;            // [m]
inline int64_t FixedDist(float d2) {
  const double d = std::min(std::sqrt(static_cast<double>(d2)), kMaxDist);
  return static_cast<int64_t>(d * kFixScale + 0.5);
}

// d2[0..count) holds the point itself (distance 0, the minimum) and its neighbours in any order:
// the mean over the count - 1 after removing one minimum.
float MeanOfSqrt(const float* d2, std::size_t count) {
  if (count <= 1) return 0.0f;
  int64_t s = 0;
  float mn = d2[0];
  for (std::size_t j = 0; j < count; ++j) {
    s += FixedDist(d2[j]);
    mn = std::min(mn, d2[j]);
  }
  s -= FixedDist(mn);
  return static_cast<float>(static_cast<double>(s) / kFixScale / static_cast<double>(count - 1));
}
}  // namespace

void MeanNeighbourDistances(const CloudView& c, const OutlierConfig& cfg, const Executor& exec, OutlierWorkspace& ws) {
  const std::size_t n = c.n;
  ws.mean_dist.resize(n);
  if (n == 0) return;
  ws.index.Build(c, cfg.index_cell_m);
  const int k = std::min(cfg.mean_k, kMaxK) + 1;  // + the point itself
  const std::size_t kk = static_cast<std::size_t>(std::min<std::size_t>(static_cast<std::size_t>(k), ws.index.size()));
  exec.ForEach(n, kGrain, [&](std::size_t b, std::size_t e) {
    // Stack scratch: no allocation inside tasks.
    uint32_t idx[kMaxK + 1];
    float d2[kMaxK + 1];
    uint64_t heap[kMaxK + 1];
    constexpr std::size_t kBuf = 1024;
    float buf[kBuf];
    // Previous point's k-th distance (+25 %): consecutive voxel centroids are neighbours, so a
    // plain radius pass at that radius nearly always holds >= k points; the k smallest of them
    // are then the k nearest overall (selected with nth_element, summed order-independently).
    // Too few or too many points fall back to the exact best-first Knn.
    float hint = 0.0f;
    for (std::size_t i = b; i < e; ++i) {
      const Vec3f q(c.x[i], c.y[i], c.z[i]);
      if (hint > 0.0f) {
        // Branch-free collection: every candidate is written, the slot advances only when it
        // lies within the hint radius; a run that could overflow the buffer aborts the pass.
        std::size_t found = 0;
        bool overflow = false;
        const float r2 = hint * hint;
        ws.index.ForEachRun(q, hint, [&](const float* px, const float* py, const float* pz, std::size_t rb,
                                         std::size_t re) {
          if (overflow || found + (re - rb) > kBuf) {
            overflow = true;
            return;
          }
          for (std::size_t j = rb; j < re; ++j) {
            const float dd = SquaredDistance(px[j], py[j], pz[j], q.x(), q.y(), q.z());
            buf[found] = dd;
            found += dd <= r2 ? 1 : 0;
          }
        });
        if (!overflow && found >= kk && kk > 0) {
          std::nth_element(buf, buf + (kk - 1), buf + found);
          ws.mean_dist[i] = MeanOfSqrt(buf, kk);
          hint = 1.25f * std::sqrt(buf[kk - 1]);
          continue;
        }
      }
      const std::size_t got =
          ws.index.Knn(q, std::span<uint32_t>(idx, static_cast<std::size_t>(k)),
                       std::span<float>(d2, static_cast<std::size_t>(k)), std::span<uint64_t>(heap, static_cast<std::size_t>(k)));
      ws.mean_dist[i] = MeanOfSqrt(d2, got);
      hint = got == static_cast<std::size_t>(k) ? 1.25f * std::sqrt(d2[got - 1]) : 0.0f;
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
