#include "geometry/plane.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

#include "geometry/error.h"
#include "geometry/simd.h"
#include "geometry/random.h"

namespace tongs {

void PlaneConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(inlier_distance_m) && inlier_distance_m > 0.0f, p, "inlier_distance_m must be > 0, got ",
              inlier_distance_m);
  TONGS_CHECK(iterations >= 1 && iterations <= 1'000'000, p, "iterations must be in [1, 1000000], got ", iterations);
  TONGS_CHECK(max_score_points >= 3, p, "max_score_points must be >= 3, got ", max_score_points);
  TONGS_CHECK(min_inlier_fraction >= 0.0f && min_inlier_fraction <= 1.0f, p,
              "min_inlier_fraction must be in [0, 1], got ", min_inlier_fraction);
  TONGS_CHECK(max_below_fraction >= 0.0f && max_below_fraction <= 1.0f, p,
              "max_below_fraction must be in [0, 1], got ", max_below_fraction);
  TONGS_CHECK(std::isfinite(remove_margin_m) && remove_margin_m >= 0.0f, p, "remove_margin_m must be >= 0, got ",
              remove_margin_m);
}

void PlaneWorkspace::Reserve(const PlaneConfig& config, std::size_t max_points) {
  score.reserve(static_cast<std::size_t>(config.iterations));
  partial.reserve(10 * (max_points / 8192 + 1));
  subset.reserve(3 * std::min<std::size_t>(max_points, static_cast<std::size_t>(config.max_score_points)));
}

namespace {

constexpr std::size_t kRefineGrain = 8192;

struct Hypothesis {
  float n[3];
  float d;  // n . p + d = 0
  bool ok;
};

Hypothesis MakeHypothesis(const CloudView& c, const Vec3f& vp, uint64_t seed, uint64_t t) {
  const uint32_t n = static_cast<uint32_t>(c.n);
  const uint32_t i0 = RandomBelow(n, seed, t, 0), i1 = RandomBelow(n, seed, t, 1), i2 = RandomBelow(n, seed, t, 2);
  const Eigen::Vector3f p0(c.x[i0], c.y[i0], c.z[i0]), p1(c.x[i1], c.y[i1], c.z[i1]), p2(c.x[i2], c.y[i2], c.z[i2]);
  Eigen::Vector3f nrm = (p1 - p0).cross(p2 - p0);
  const float len = nrm.norm();
  Hypothesis h{};
  // Degenerate (repeated or collinear) triples: |cross| below 1e-10 m^2 (1e-5 m x 1e-5 m).
  if (!(len > 1e-10f)) return h;
  nrm /= len;
  if (nrm.dot(vp - p0) < 0.0f) nrm = -nrm;  // camera side positive
  h.n[0] = nrm.x(); h.n[1] = nrm.y(); h.n[2] = nrm.z();
  h.d = -nrm.dot(p0);
  h.ok = true;
  return h;
}

// Inliers and points below of plane (n, d) among the scoring subset j -> point floor(j * n / m),
// j < m, given as contiguous columns sx/sy/sz (gathered once per call: no 64-bit division per
// point and hypothesis; same points, same float expression). Cloned per ISA: the AVX-512 clone
// scores 16 points per instruction (256 hypotheses x 14706 points on table_mug: see
// bench/RESULTS_geometry.md). fp-contract=off keeps n0 x + n1 y + n2 z + d unfused in every clone,
// so every clone rounds as the portable code does.
#pragma GCC push_options
#pragma GCC optimize("fp-contract=off")
TONGS_TARGET_CLONES("avx512f", "avx2", "default") void CountBand(
    const float* __restrict sx, const float* __restrict sy, const float* __restrict sz, std::size_t m, float n0,
    float n1, float n2, float d, float thr, uint32_t* count_out, uint32_t* below_out) {
  uint32_t count = 0, below = 0;
  for (std::size_t j = 0; j < m; ++j) {
    const float dist = n0 * sx[j] + n1 * sy[j] + n2 * sz[j] + d;
    count += std::fabs(dist) <= thr ? 1u : 0u;
    below += dist < -thr ? 1u : 0u;
  }
  *count_out = count;
  *below_out = below;
}
#pragma GCC pop_options

uint32_t Score(const float* sx, const float* sy, const float* sz, const Hypothesis& h, std::size_t m, float thr,
               float max_below) {
  if (!h.ok) return 0;
  uint32_t count = 0, below = 0;
  CountBand(sx, sy, sz, m, h.n[0], h.n[1], h.n[2], h.d, thr, &count, &below);
  return static_cast<double>(below) <= static_cast<double>(max_below) * static_cast<double>(m - count) ? count : 0;
}

// Least-squares refit on the inliers of (n, d) over the whole cloud: 10 sums per chunk
// (count, centroid shift sums, second moments relative to a reference point), combined in
// chunk order. Returns false if fewer than 3 inliers.
template <class ForChunks>
bool Refine(const CloudView& c, const float n_in[3], float d_in, float thr, ForChunks&& for_chunks,
            std::vector<double>& partial, Eigen::Vector3d& n_out, double& d_out) {
  const std::size_t chunks = (c.n + kRefineGrain - 1) / kRefineGrain;
  partial.assign(chunks * 10, 0.0);
  // Reference point for shifted sums: the plane point closest to the origin (any fixed point).
  const double rx = -d_in * n_in[0], ry = -d_in * n_in[1], rz = -d_in * n_in[2];
  for_chunks(c.n, kRefineGrain, [&](std::size_t b, std::size_t e) {
    double* s = partial.data() + (b / kRefineGrain) * 10;
    for (std::size_t i = b; i < e; ++i) {
      const float dist = n_in[0] * c.x[i] + n_in[1] * c.y[i] + n_in[2] * c.z[i] + d_in;
      if (!(std::fabs(dist) <= thr)) continue;
      const double x = c.x[i] - rx, y = c.y[i] - ry, z = c.z[i] - rz;
      s[0] += 1; s[1] += x; s[2] += y; s[3] += z;
      s[4] += x * x; s[5] += x * y; s[6] += x * z; s[7] += y * y; s[8] += y * z; s[9] += z * z;
    }
  });
  double t[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  for (std::size_t k = 0; k < chunks; ++k)
    for (int f = 0; f < 10; ++f) t[f] += partial[k * 10 + static_cast<std::size_t>(f)];
  if (t[0] < 3) return false;
  const double inv = 1.0 / t[0];
  const Eigen::Vector3d m(t[1] * inv, t[2] * inv, t[3] * inv);
  Eigen::Matrix3d C;
  C << t[4] * inv - m.x() * m.x(), t[5] * inv - m.x() * m.y(), t[6] * inv - m.x() * m.z(),
       t[5] * inv - m.x() * m.y(), t[7] * inv - m.y() * m.y(), t[8] * inv - m.y() * m.z(),
       t[6] * inv - m.x() * m.z(), t[8] * inv - m.y() * m.z(), t[9] * inv - m.z() * m.z();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  n_out = es.eigenvectors().col(0).normalized();
  const Eigen::Vector3d centroid = m + Eigen::Vector3d(rx, ry, rz);
  d_out = -n_out.dot(centroid);
  return std::isfinite(d_out) && n_out.allFinite();
}

// Inliers and points below (fixed chunks, summed in chunk order).
template <class ForChunks>
void CountInliers(const CloudView& c, PlaneFit& p, float thr, ForChunks&& for_chunks, std::vector<double>& partial) {
  const std::size_t chunks = (c.n + kRefineGrain - 1) / kRefineGrain;
  partial.assign(2 * chunks, 0.0);
  for_chunks(c.n, kRefineGrain, [&](std::size_t b, std::size_t e) {
    std::size_t k = 0, below = 0;
    for (std::size_t i = b; i < e; ++i) {
      const float s = p.SignedDistance(c.x[i], c.y[i], c.z[i]);
      k += std::fabs(s) <= thr;
      below += s < -thr;
    }
    partial[2 * (b / kRefineGrain)] = static_cast<double>(k);
    partial[2 * (b / kRefineGrain) + 1] = static_cast<double>(below);
  });
  double in = 0, below = 0;
  for (std::size_t k = 0; k < chunks; ++k) {
    in += partial[2 * k];
    below += partial[2 * k + 1];
  }
  p.inliers = static_cast<std::size_t>(in);
  p.below = static_cast<std::size_t>(below);
}

template <class ForChunks>
PlaneFit FitImpl(const CloudView& c, const Vec3f& viewpoint, const PlaneConfig& cfg, uint64_t seed,
                 ForChunks&& for_chunks, std::vector<uint32_t>& score, std::vector<double>& partial,
                 std::vector<float>& subset) {
  PlaneFit fit;
  if (c.n < 3) return fit;
  const std::size_t iters = static_cast<std::size_t>(cfg.iterations);
  const std::size_t npts = c.n;
  const std::size_t m = std::min<std::size_t>(npts, static_cast<std::size_t>(cfg.max_score_points));
  const float thr = cfg.inlier_distance_m;
  const float *sx = c.x, *sy = c.y, *sz = c.z;
  if (m < npts) {
    subset.resize(3 * m);
    float* gx = subset.data();
    float* gy = gx + m;
    float* gz = gy + m;
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t i = static_cast<std::size_t>((static_cast<uint64_t>(j) * npts) / m);
      gx[j] = c.x[i]; gy[j] = c.y[i]; gz[j] = c.z[i];
    }
    sx = gx; sy = gy; sz = gz;
  }
  score.resize(iters);
  for_chunks(iters, 4, [&](std::size_t b, std::size_t e) {
    for (std::size_t t = b; t < e; ++t)
      score[t] = Score(sx, sy, sz, MakeHypothesis(c, viewpoint, seed, t), m, thr, cfg.max_below_fraction);
  });
  std::size_t best = 0;
  for (std::size_t t = 1; t < iters; ++t)
    if (score[t] > score[best]) best = t;  // strict: lowest t wins ties
  if (score[best] == 0) return fit;
  const Hypothesis h = MakeHypothesis(c, viewpoint, seed, best);
  if (!h.ok) return fit;
  Eigen::Vector3d n;
  double d;
  if (!Refine(c, h.n, h.d, thr, for_chunks, partial, n, d)) return fit;
  // Orient toward the camera: the viewpoint lies on the positive side.
  if (n.dot(viewpoint.cast<double>()) + d < 0.0) {
    n = -n;
    d = -d;
  }
  fit.normal = n.cast<float>();
  fit.offset_m = static_cast<float>(-d);
  CountInliers(c, fit, thr, for_chunks, partial);
  fit.found = fit.inliers >= 3 &&
              static_cast<double>(fit.inliers) >= static_cast<double>(cfg.min_inlier_fraction) * static_cast<double>(c.n) &&
              static_cast<double>(fit.below) <=
                  static_cast<double>(cfg.max_below_fraction) * static_cast<double>(c.n - fit.inliers);
  return fit;
}

}  // namespace

PlaneFit FitPlaneRansac(const CloudView& c, const Vec3f& viewpoint, const PlaneConfig& cfg, uint64_t seed,
                        const Executor& exec, PlaneWorkspace& ws) {
  auto par = [&](std::size_t n, std::size_t grain, auto&& body) { exec.ForEach(n, grain, body); };
  return FitImpl(c, viewpoint, cfg, seed, par, ws.score, ws.partial, ws.subset);
}

PlaneFit FitPlaneRansacReference(const CloudView& c, const Vec3f& viewpoint, const PlaneConfig& cfg, uint64_t seed) {
  auto serial = [](std::size_t n, std::size_t grain, auto&& body) {
    for (std::size_t b = 0; b < n; b += grain) body(b, std::min(n, b + grain));
  };
  std::vector<uint32_t> score;
  std::vector<double> partial;
  std::vector<float> subset;
  return FitImpl(c, viewpoint, cfg, seed, serial, score, partial, subset);
}

std::size_t MarkPlanePoints(const CloudView& c, const PlaneFit& plane, const PlaneConfig& cfg, const Executor& exec,
                            std::vector<uint8_t>& keep) {
  keep.resize(c.n);
  if (!plane.found) {
    std::fill(keep.begin(), keep.end(), uint8_t{1});
    return 0;
  }
  const float margin = cfg.remove_margin_m;
  const bool below = cfg.remove_below;
  exec.ForEach(c.n, 8192, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      const float s = plane.SignedDistance(c.x[i], c.y[i], c.z[i]);
      keep[i] = below ? (s > margin) : (std::fabs(s) > margin);
    }
  });
  std::size_t removed = 0;
  for (std::size_t i = 0; i < c.n; ++i) removed += !keep[i];
  return removed;
}

}  // namespace tongs
