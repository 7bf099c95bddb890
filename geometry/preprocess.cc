#include "geometry/preprocess.h"

#include <chrono>
#include <cmath>

#include "geometry/error.h"

namespace tongs {

void WorkspaceConfig::Validate(std::string_view p) const {
  const float lo[3] = {min_x, min_y, min_z}, hi[3] = {max_x, max_y, max_z};
  const char* names[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    TONGS_CHECK(std::isfinite(lo[a]) && std::isfinite(hi[a]), p, "min_", names[a], "/max_", names[a],
                " must be finite, got ", lo[a], ", ", hi[a]);
    TONGS_CHECK(lo[a] < hi[a], p, "min_", names[a], " must be < ", p, "max_", names[a], ", got ", lo[a],
                " >= ", hi[a]);
  }
}

void PreprocessConfig::Validate(std::string_view p) const {
  const std::string s(p);
  workspace.Validate(s + "workspace.");
  voxel.Validate(s + "voxel.");
  outliers.Validate(s + "outliers.");
  plane.Validate(s + "plane.");
  normals.Validate(s + "normals.");
}

PreprocessConfig PreprocessConfigFor(PreprocessMode mode) {
  PreprocessConfig c;
  if (mode == PreprocessMode::kGpd) {
    // GPD SPEC (b): NaN removal, workspace, voxelize 3 mm, normals 3 cm; no outlier filter. The
    // plane is still fitted (the improved kernels may ask for it) but not removed.
    c.outliers.enabled = false;
    c.plane.remove = false;
  }
  return c;
}

void PreprocessWorkspace::Reserve(const PreprocessConfig& config, std::size_t max_points, int) {
  voxel.Reserve(max_points);
  outliers.Reserve(max_points);
  plane.Reserve(config.plane, max_points);
  keep.reserve(max_points);
}

std::size_t CropToWorkspace(Cloud& cloud, const WorkspaceConfig& cfg, const Executor& exec,
                            std::vector<uint8_t>& keep) {
  const std::size_t n = cloud.size();
  keep.resize(n);
  exec.ForEach(n, 16384, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) keep[i] = cfg.Contains(cloud.x[i], cloud.y[i], cloud.z[i]);
  });
  std::size_t removed = 0;
  for (std::size_t i = 0; i < n; ++i) removed += !keep[i];
  if (removed) cloud.Compact(keep);
  return removed;
}

namespace {
double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

// The first pass over the raw cloud, all in one read of each point (it was four: the view
// index check, the finite filter, the crop test and the compaction): points with a non-finite
// coordinate are dropped, and with `box` those not strictly inside it (GPD SPEC (b)), kept in
// order and compacted in place. Every point is written to its slot and the slot advances only if
// the point is kept, so the loop has no data-dependent branch. Returns the finite count; a view
// index out of range is reported after the pass (the cloud is then of no use), with its first point.
template <bool kNormals>
std::size_t FilterFirstPass(Cloud& cloud, const WorkspaceConfig* box) {
  const std::size_t n = cloud.size();
  const std::size_t n_views = cloud.viewpoints.size();
  float *x = cloud.x.data(), *y = cloud.y.data(), *z = cloud.z.data();
  float *nx = cloud.nx.data(), *ny = cloud.ny.data(), *nz = cloud.nz.data(), *cv = cloud.curvature.data();
  uint16_t* vi = cloud.view_index.data();
  std::size_t o = 0, finite = 0, bad_view = n;
  uint16_t bad_index = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const float px = x[i], py = y[i], pz = z[i];
    const uint16_t v = vi[i];
    if (v >= n_views && bad_view == n) {
      bad_view = i;
      bad_index = v;
    }
    const bool fin = std::isfinite(px) && std::isfinite(py) && std::isfinite(pz);
    finite += fin;
    const bool keep = fin && (box == nullptr || box->Contains(px, py, pz));
    x[o] = px;
    y[o] = py;
    z[o] = pz;
    vi[o] = v;
    if constexpr (kNormals) {
      nx[o] = nx[i];
      ny[o] = ny[i];
      nz[o] = nz[i];
      cv[o] = cv[i];
    }
    o += keep;
  }
  TONGS_CHECK(bad_view == n, "Preprocess: point ", bad_view, " has view_index ", bad_index, " but the cloud has ",
              n_views, " viewpoints");
  cloud.Resize(o);
  return finite;
}

}  // namespace

PreprocessResult Preprocess(Cloud& cloud, const PreprocessConfig& cfg, const Executor& exec, PreprocessWorkspace& ws,
                            const Deadline& deadline) {
  // The config is validated once by the owner (Planner, tools); here only the cloud is checked,
  // without allocating.
  TONGS_CHECK(!cloud.viewpoints.empty(), "Preprocess: cloud has no viewpoint");
  PreprocessResult res;
  const auto t0 = Clock::now();
  res.counts.input = cloud.size();

  // Non-finite points never enter the pipeline (readers drop them already; raw views may not),
  // and the workspace crop (GPD SPEC (b): strict inequalities), in one pass.
  const WorkspaceConfig* box = cfg.workspace.enabled ? &cfg.workspace : nullptr;
  res.counts.finite = cloud.has_normals() ? FilterFirstPass<true>(cloud, box) : FilterFirstPass<false>(cloud, box);
  res.counts.cropped = cloud.size();
  const auto t1 = Clock::now();
  res.times.crop_ms = Ms(t0, t1);
  // Each step checks the deadline first; the cloud of a stopped call is of no use downstream.
  auto stop = [&]() {
    res.stopped = deadline.Expired();
    return res.stopped;
  };
  if (stop()) return res;

  // HCR'18 §3.1: voxel grid (centroids; not GPD's corner-snapped duplicates, SPEC NOTE 2).
  if (cfg.voxel.enabled) VoxelDownsample(cloud, cfg.voxel.leaf_m, exec, ws.voxel, deadline);
  res.counts.voxelized = cloud.size();
  const auto t2 = Clock::now();
  res.times.voxel_ms = cfg.voxel.enabled ? Ms(t1, t2) : 0.0;
  if (stop()) return res;

  // HCR'18 §3.1: outlier removal.
  if (cfg.outliers.enabled) RemoveStatisticalOutliers(cloud, cfg.outliers, exec, ws.outliers, deadline);
  res.counts.inliers = cloud.size();
  const auto t3 = Clock::now();
  res.times.outliers_ms = cfg.outliers.enabled ? Ms(t2, t3) : 0.0;
  if (stop()) return res;

  // HCR'18 §3.1: the support surface is removed; its normal is kept for §3.2.3.
  if (cfg.plane.enabled) {
    res.plane = FitPlaneRansac(cloud.view(), cloud.viewpoints[0], cfg.plane, cfg.seed, exec, ws.plane);
    if (cfg.plane.remove && res.plane.found) {
      if (MarkPlanePoints(cloud.view(), res.plane, cfg.plane, exec, ws.keep) > 0) cloud.Compact(ws.keep);
    }
  }
  res.counts.plane_removed = res.counts.inliers - cloud.size();
  const auto t4 = Clock::now();
  res.times.plane_ms = cfg.plane.enabled ? Ms(t3, t4) : 0.0;
  if (stop()) return res;

  // Normals + curvature from the local covariance, oriented to each point's camera.
  if (cfg.normals.enabled) {
    ws.index.Build(cloud.view(), cfg.normals.IndexCell());
    const std::size_t bad = EstimateNormals(cloud, cfg.normals, ws.index, exec, ws.keep, deadline);
    if (stop()) return res;
    if (bad) {
      // Isolated points have no surface: drop them and re-index the final cloud.
      cloud.Compact(ws.keep);
      ws.index.Build(cloud.view(), cfg.normals.IndexCell());
    }
  }
  res.counts.output = cloud.size();
  const auto t5 = Clock::now();
  res.times.normals_ms = cfg.normals.enabled ? Ms(t4, t5) : 0.0;
  res.times.total_ms = Ms(t0, t5);
  return res;
}

}  // namespace tongs
