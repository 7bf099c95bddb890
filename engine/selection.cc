#include "engine/selection.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "geometry/error.h"

namespace tongs {

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Ranking order: score descending, then index ascending — a total order, so std::sort is
// deterministic without a stable sort.
template <class ScoreFn>
void RankByScore(std::vector<uint32_t>& idx, ScoreFn score) {
  std::sort(idx.begin(), idx.end(), [&](uint32_t a, uint32_t b) {
    const float sa = score(a), sb = score(b);
    if (sa != sb) return sa > sb;
    return a < b;
  });
}

// Final ranking: S descending with a total tie-break, so std::sort (which, unlike
// std::stable_sort, never allocates) is deterministic. Originals and generated candidates that
// share an index differ in their flags (kNeighbour / kClusterMean).
bool BetterGrasp(const Grasp& a, const Grasp& b) {
  if (a.score != b.score) return a.score > b.score;
  if (a.cluster != b.cluster) return a.cluster < b.cluster;
  if (a.flags != b.flags) return a.flags < b.flags;
  return a.candidate < b.candidate;
}

Mat3 NearestRotation(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

// The parallel hand's twin: a 180° turn about the approach flips binormal and axis.
Mat3 Twin(const Mat3& r) {
  Mat3 t = r;
  t.col(1) = -t.col(1);
  t.col(2) = -t.col(2);
  return t;
}

double GeodesicAngle(const Mat3& a, const Mat3& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) * 0.5, -1.0, 1.0);
  return std::acos(c);
}

void SetPose(CandidateBatch& b, std::size_t i, const Vec3& sample, const Mat3& R) {
  b.sx[i] = static_cast<float>(sample.x());
  b.sy[i] = static_cast<float>(sample.y());
  b.sz[i] = static_cast<float>(sample.z());
  b.set_rotation(i, R);
  const Vec3 palm = sample + R * Vec3(b.bottom_m[i], b.center_m[i], 0.0);
  b.px[i] = static_cast<float>(palm.x());
  b.py[i] = static_cast<float>(palm.y());
  b.pz[i] = static_cast<float>(palm.z());
}

void SelectGpd(const CandidateBatch& c, const SelectionConfig& cfg, SelectionWorkspace& ws,
               std::vector<Grasp>& out) {
  const std::size_t n_sel = std::min<std::size_t>(ws.order.size(), static_cast<std::size_t>(cfg.num_output));
  if (cfg.gpd_min_inliers <= 0) {
    for (std::size_t r = 0; r < n_sel; ++r) out.push_back(ToGrasp(c, ws.order[r]));
    return;
  }
  // GPD SPEC (e) 4: clustering over the already-selected top-N only.
  const double cos_thresh = std::cos(cfg.gpd_axis_angle_deg * kDegToRad);
  std::vector<Grasp>& clustered = ws.pool;
  clustered.clear();
  for (std::size_t i = 0; i < n_sel; ++i) {
    const uint32_t ci = ws.order[i];
    const Mat3 Ri = c.rotation(ci);
    const Vec3 axis_i = Ri.col(2), pos_i = c.palm(ci);
    const Mat3 ortho = Mat3::Identity() - axis_i * axis_i.transpose();
    int inliers = 0;
    double sum = 0, sum_sq = 0;
    Vec3 pos_sum = Vec3::Zero();
    for (std::size_t j = 0; j < n_sel; ++j) {
      if (i == j) continue;
      const uint32_t cj = ws.order[j];
      const Vec3 axis_j = c.rotation(cj).col(2);
      if (std::abs(axis_i.dot(axis_j)) <= cos_thresh) continue;
      const Vec3 delta = pos_i - c.palm(cj);
      if (delta.norm() > cfg.gpd_distance_m || (ortho * delta).norm() > cfg.gpd_axis_distance_m) continue;
      ++inliers;
      sum += c.score[cj];
      sum_sq += double{c.score[cj]} * c.score[cj];
      pos_sum += c.palm(cj);
    }
    if (inliers < cfg.gpd_min_inliers) continue;
    const double mean = sum / inliers;
    const double var = std::max(0.0, sum_sq / inliers - mean * mean);  // population variance
    Grasp g = ToGrasp(c, ci);
    g.T_base_grasp.translation() = pos_sum / inliers;
    g.score_cnn = g.score_cluster = g.score =
        static_cast<float>(mean - 2.576 * std::sqrt(var) / std::sqrt(static_cast<double>(inliers)));
    g.cluster = static_cast<int32_t>(i);
    clustered.push_back(g);
  }
  for (const Grasp& g : clustered) out.push_back(g);
  // GPD appends all selected hands when 3 or fewer clusters result (grasp_detector.cpp:288-294).
  if (clustered.size() <= 3)
    for (std::size_t r = 0; r < n_sel; ++r) out.push_back(ToGrasp(c, ws.order[r]));
  std::sort(out.begin(), out.end(), BetterGrasp);
}

void SelectNeighbour(const CandidateBatch& c, const SelectionConfig& cfg, NeighbourScorer* scorer,
                     SelectionWorkspace& ws, std::vector<Grasp>& out) {
  const std::size_t n_top = std::min<std::size_t>(ws.order.size(), static_cast<std::size_t>(cfg.top_n));
  const double max_angle = cfg.cluster_angle_deg * kDegToRad;

  // Step 2: greedy clustering in rank order; seeds are the best member of each cluster.
  ws.cluster_of.assign(n_top, -1);
  ws.seeds.clear();
  ws.cluster_size.clear();
  for (std::size_t r = 0; r < n_top; ++r) {
    const uint32_t ci = ws.order[r];
    const Mat3 Ri = c.rotation(ci);
    for (std::size_t k = 0; k < ws.seeds.size(); ++k) {
      const uint32_t cs = ws.order[ws.seeds[k]];
      if ((c.palm(ci) - c.palm(cs)).norm() > cfg.cluster_distance_m) continue;
      if (SymmetricRotationAngle(Ri, c.rotation(cs)) > max_angle) continue;
      ws.cluster_of[r] = static_cast<int32_t>(k);
      ++ws.cluster_size[k];
      break;
    }
    if (ws.cluster_of[r] < 0) {
      ws.cluster_of[r] = static_cast<int32_t>(ws.seeds.size());
      ws.seeds.push_back(static_cast<uint32_t>(r));
      ws.cluster_size.push_back(1);
    }
  }
  const std::size_t n_clusters = ws.seeds.size();

  // Steps 3 and 4: top-ups around small clusters' seeds, then every cluster's mean pose.
  CandidateBatch& x = ws.extra;
  x.Resize(0);
  ws.extra_cluster.clear();
  const double d = cfg.neighbour_shift_m, e = cfg.neighbour_angle_deg * kDegToRad;
  for (std::size_t k = 0; k < n_clusters; ++k) {
    const uint32_t seed = ws.order[ws.seeds[k]];
    const int missing = cfg.min_cluster_size - static_cast<int>(ws.cluster_size[k]);
    const Mat3 R = c.rotation(seed);
    const Vec3 s = c.sample(seed);
    for (int m = 0; m < std::min(missing, 8); ++m) {
      // Deterministic perturbation list: ±shift along binormal, ±shift along axis,
      // ±turn about axis, ±turn about binormal (about the sample point).
      const double sign = (m % 2 == 0) ? 1.0 : -1.0;
      Vec3 s2 = s;
      Mat3 R2 = R;
      switch (m / 2) {
        case 0: s2 += sign * d * R.col(1); break;
        case 1: s2 += sign * d * R.col(2); break;
        case 2: R2 = Eigen::AngleAxisd(sign * e, R.col(2)).toRotationMatrix() * R; break;
        default: R2 = Eigen::AngleAxisd(sign * e, R.col(1)).toRotationMatrix() * R; break;
      }
      const std::size_t i = x.size;
      x.Resize(i + 1);
      x.CopyFrom(i, c, seed);
      SetPose(x, i, s2, R2);
      x.flags[i] = cand::kNeighbour;
      x.score[i] = 0;
      ws.extra_cluster.push_back(static_cast<int32_t>(k));
    }
  }
  for (std::size_t k = 0; k < n_clusters; ++k) {
    const uint32_t seed = ws.order[ws.seeds[k]];
    const Mat3 Rs = c.rotation(seed);
    Mat3 rsum = Mat3::Zero();
    Vec3 ssum = Vec3::Zero();
    double bottom = 0, top = 0, center = 0, width = 0, depth = 0;
    int n = 0;
    for (std::size_t r = 0; r < n_top; ++r) {
      if (ws.cluster_of[r] != static_cast<int32_t>(k)) continue;
      const uint32_t ci = ws.order[r];
      const Mat3 Ri = c.rotation(ci);
      // Average each member in the symmetric form closest to the seed.
      rsum += GeodesicAngle(Rs, Ri) <= GeodesicAngle(Rs, Twin(Ri)) ? Ri : Twin(Ri);
      ssum += c.sample(ci);
      bottom += c.bottom_m[ci]; top += c.top_m[ci]; center += c.center_m[ci];
      width += c.width_m[ci]; depth += c.depth_m[ci];
      ++n;
    }
    if (n < 2) continue;  // the mean of one pose is the pose itself
    const std::size_t i = x.size;
    x.Resize(i + 1);
    x.CopyFrom(i, c, seed);
    x.bottom_m[i] = static_cast<float>(bottom / n);
    x.top_m[i] = static_cast<float>(top / n);
    x.center_m[i] = static_cast<float>(center / n);
    x.width_m[i] = static_cast<float>(width / n);
    x.depth_m[i] = static_cast<float>(depth / n);
    SetPose(x, i, ssum / n, NearestRotation(rsum / n));
    x.flags[i] = cand::kClusterMean;
    x.score[i] = 0;
    ws.extra_cluster.push_back(static_cast<int32_t>(k));
  }
  if (x.size > 0 && scorer) scorer->CheckAndScore(x);

  // Step 5: S_k per cluster over valid members, then Eq. 1.
  ws.cluster_sum.assign(n_clusters, 0.0);
  ws.cluster_count.assign(n_clusters, 0);
  for (std::size_t r = 0; r < n_top; ++r) {
    ws.cluster_sum[ws.cluster_of[r]] += c.score[ws.order[r]];
    ++ws.cluster_count[ws.cluster_of[r]];
  }
  for (std::size_t i = 0; i < x.size; ++i) {
    if (!scorer || !(x.flags[i] & cand::kValid)) continue;
    ws.cluster_sum[ws.extra_cluster[i]] += x.score[i];
    ++ws.cluster_count[ws.extra_cluster[i]];
  }
  const auto alpha = static_cast<float>(cfg.alpha);
  auto finish = [&](Grasp g, int32_t k) {
    g.cluster = k;
    g.score_cluster = static_cast<float>(ws.cluster_sum[k] / ws.cluster_count[k]);
    g.score = alpha * g.score_cnn + (1.0f - alpha) * g.score_cluster;
    ws.pool.push_back(g);
  };
  ws.pool.clear();
  for (std::size_t r = 0; r < n_top; ++r) finish(ToGrasp(c, ws.order[r]), ws.cluster_of[r]);
  for (std::size_t i = 0; i < x.size; ++i)
    if (scorer && (x.flags[i] & cand::kValid)) {
      Grasp g = ToGrasp(x, i);
      g.candidate = static_cast<uint32_t>(i);
      finish(g, ws.extra_cluster[i]);
    }
  std::sort(ws.pool.begin(), ws.pool.end(), BetterGrasp);
  const std::size_t n_out = std::min<std::size_t>(ws.pool.size(), static_cast<std::size_t>(cfg.num_output));
  out.insert(out.end(), ws.pool.begin(), ws.pool.begin() + static_cast<std::ptrdiff_t>(n_out));
}

}  // namespace

void SelectionConfig::Validate(std::string_view p) const {
  TONGS_CHECK(num_output >= 1, p, "num_output must be >= 1, got ", num_output);
  TONGS_CHECK(gpd_min_inliers >= 0, p, "gpd_min_inliers must be >= 0, got ", gpd_min_inliers);
  TONGS_CHECK(gpd_axis_angle_deg > 0 && gpd_axis_angle_deg <= 90, p,
              "gpd_axis_angle_deg must be in (0, 90], got ", gpd_axis_angle_deg);
  TONGS_CHECK(gpd_distance_m > 0, p, "gpd_distance_m must be > 0, got ", gpd_distance_m);
  TONGS_CHECK(gpd_axis_distance_m > 0, p, "gpd_axis_distance_m must be > 0, got ", gpd_axis_distance_m);
  TONGS_CHECK(top_n >= 1 && top_n <= 10000, p, "top_n must be in [1, 10000], got ", top_n);
  TONGS_CHECK(min_cluster_size >= 1 && min_cluster_size <= 9, p, "min_cluster_size must be in [1, 9], got ",
              min_cluster_size);
  TONGS_CHECK(cluster_distance_m > 0, p, "cluster_distance_m must be > 0, got ", cluster_distance_m);
  TONGS_CHECK(cluster_angle_deg > 0 && cluster_angle_deg <= 180, p, "cluster_angle_deg must be in (0, 180], got ",
              cluster_angle_deg);
  TONGS_CHECK(neighbour_shift_m >= 0, p, "neighbour_shift_m must be >= 0, got ", neighbour_shift_m);
  TONGS_CHECK(neighbour_angle_deg >= 0, p, "neighbour_angle_deg must be >= 0, got ", neighbour_angle_deg);
  TONGS_CHECK(alpha >= 0 && alpha <= 1, p, "alpha must be in [0, 1], got ", alpha);
}

void SelectionWorkspace::Reserve(const SelectionConfig& cfg, std::size_t max_candidates) {
  const std::size_t top = static_cast<std::size_t>(cfg.top_n);
  order.reserve(max_candidates);
  cluster_of.reserve(top);
  seeds.reserve(top);
  cluster_size.reserve(top);
  cluster_sum.reserve(top);
  cluster_count.reserve(top);
  extra_cluster.reserve(cfg.MaxExtraCandidates());
  extra.Reserve(cfg.MaxExtraCandidates());
  pool.reserve(top + cfg.MaxExtraCandidates() + static_cast<std::size_t>(cfg.num_output));
}

double SymmetricRotationAngle(const Mat3& a, const Mat3& b) {
  return std::min(GeodesicAngle(a, b), GeodesicAngle(a, Twin(b)));
}

Grasp ToGrasp(const CandidateBatch& b, std::size_t i) {
  Grasp g;
  g.T_base_grasp.linear() = b.rotation(i);
  g.T_base_grasp.translation() = b.palm(i);
  g.sample_base = b.sample(i);
  g.width_m = b.width_m[i];
  g.depth_m = b.depth_m[i];
  g.finger_length_m = double{b.top_m[i]} - b.bottom_m[i];
  g.score_cnn = g.score_cluster = g.score = b.score[i];
  g.flags = b.flags[i];
  g.candidate = static_cast<uint32_t>(i);
  return g;
}

void SelectGrasps(const CandidateBatch& c, const SelectionConfig& cfg, NeighbourScorer* scorer,
                  SelectionWorkspace& ws, std::vector<Grasp>& out) {
  out.clear();
  ws.order.clear();
  for (std::size_t i = 0; i < c.size; ++i)
    if (c.flags[i] & cand::kValid) ws.order.push_back(static_cast<uint32_t>(i));
  RankByScore(ws.order, [&](uint32_t i) { return c.score[i]; });
  if (cfg.strategy == SelectionStrategy::kGpd)
    SelectGpd(c, cfg, ws, out);
  else
    SelectNeighbour(c, cfg, scorer, ws, out);
}

}  // namespace tongs
