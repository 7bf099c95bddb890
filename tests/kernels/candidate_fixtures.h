// Fixtures for the candidate-generation tests: GPD's conformance cloud (krylon, with GPD's own
// normals) and real clouds from ../shared/data/clouds with test-only preprocessing (voxel grid,
// PCA normals oriented to the camera, lowest-cluster support plane), standing in for
// geometry/preprocess until it lands. Read from TONGS_SHARED_DIR at test time.
#pragma once

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/io/cloud_io.h"
#include "geometry/random.h"
#include "geometry/spatial_index.h"
#include "kernels/sampler.h"
#include "npy.h"

namespace tongs::test {

inline std::string SharedPath(const std::string& rel) { return std::string(TONGS_SHARED_DIR) + "/" + rel; }
inline std::string ConformancePath(const std::string& name) {
  return SharedPath("reference/gpd/conformance/" + name);
}

/// GPD's preprocessed krylon cloud with its normals (f8 -> f32 is exact: PCL computed them in float).
inline Cloud LoadConformanceCloud() {
  const auto pts = ReadNpy(ConformancePath("cloud_points.npy")).as<float>();
  const auto nrm = ReadNpy(ConformancePath("cloud_normals.npy")).as<double>();
  const std::size_t n = pts.size() / 3;
  Cloud c(n);
  for (std::size_t i = 0; i < n; ++i) {
    c.x[i] = pts[3 * i]; c.y[i] = pts[3 * i + 1]; c.z[i] = pts[3 * i + 2];
    c.nx[i] = static_cast<float>(nrm[3 * i]); c.ny[i] = static_cast<float>(nrm[3 * i + 1]);
    c.nz[i] = static_cast<float>(nrm[3 * i + 2]);
  }
  c.set_has_normals(true);
  return c;
}

/// Test-only preprocessing of a raw cloud: points farther than max_range from `viewpoint` dropped,
/// voxel grid (centroids, cell voxel_m, cells in key order), PCA normals over radius normal_r
/// oriented toward `viewpoint`. Deterministic.
inline Cloud Preprocess(const Cloud& raw, const Vec3f& viewpoint, float voxel_m, float normal_r = 0.015f,
                        float max_range = 1.6f) {
  struct Acc { double x = 0, y = 0, z = 0; int n = 0; };
  std::unordered_map<uint64_t, Acc> cells;
  std::vector<uint64_t> keys;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const float x = raw.x[i], y = raw.y[i], z = raw.z[i];
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
    if ((Vec3f(x, y, z) - viewpoint).squaredNorm() > max_range * max_range) continue;
    const auto ix = static_cast<int64_t>(std::floor(x / voxel_m)) + (1 << 20);
    const auto iy = static_cast<int64_t>(std::floor(y / voxel_m)) + (1 << 20);
    const auto iz = static_cast<int64_t>(std::floor(z / voxel_m)) + (1 << 20);
    const uint64_t key = (static_cast<uint64_t>(ix) << 42) | (static_cast<uint64_t>(iy) << 21) | static_cast<uint64_t>(iz);
    auto [it, fresh] = cells.try_emplace(key);
    if (fresh) keys.push_back(key);
    it->second.x += x; it->second.y += y; it->second.z += z; ++it->second.n;
  }
  std::sort(keys.begin(), keys.end());
  Cloud c(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const Acc& a = cells[keys[i]];
    c.x[i] = static_cast<float>(a.x / a.n); c.y[i] = static_cast<float>(a.y / a.n); c.z[i] = static_cast<float>(a.z / a.n);
  }
  SpatialIndex index;
  index.Build(c.view(), normal_r);
  std::vector<uint32_t> nb;
  for (std::size_t i = 0; i < c.size(); ++i) {
    nb.clear();
    index.RadiusSearch(c.point(i), normal_r, nb);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (uint32_t j : nb) mean += c.point(j).cast<double>();
    mean /= static_cast<double>(nb.size());
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (uint32_t j : nb) {
      const Eigen::Vector3d d = c.point(j).cast<double>() - mean;
      C += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    Eigen::Vector3d n = es.eigenvectors().col(0);
    if (nb.size() < 3 || !n.allFinite()) n = (viewpoint - c.point(i)).cast<double>();
    if (n.dot((viewpoint - c.point(i)).cast<double>()) < 0) n = -n;
    c.set_normal(i, n.cast<float>().normalized());
  }
  c.viewpoints = {viewpoint};
  c.set_has_normals(true);
  return c;
}

/// A real cloud from ../shared/data/clouds (camera frame, camera at the origin), preprocessed.
inline Cloud LoadRealCloud(const std::string& file, float voxel_m = 0.004f, float normal_r = 0.015f,
                           float max_range = 1.6f) {
  return Preprocess(ReadCloud(SharedPath("data/clouds/" + file)), Vec3f::Zero(), voxel_m, normal_r, max_range);
}

/// A scene for the plane-dependent tests: a real cloud (camera frame) whose dominant plane is
/// found by a deterministic RANSAC (300 hypotheses from counter-based draws, 8 mm inliers) and
/// removed, as preprocessing (§3.1) does; the plane normal points toward the camera (up).
struct Scene {
  Cloud cloud;
  SupportPlane plane;
};
inline Scene FindAndRemovePlane(Cloud c) {
  const std::size_t n = c.size();
  std::size_t best = 0;
  Eigen::Vector3f bn(0, 0, 1);
  float bd = 0;
  for (uint64_t h = 0; h < 300 && n >= 3; ++h) {
    const Vec3f a = c.point(RandomBelow(static_cast<uint32_t>(n), 7, h, 0));
    const Vec3f b = c.point(RandomBelow(static_cast<uint32_t>(n), 7, h, 1));
    const Vec3f d = c.point(RandomBelow(static_cast<uint32_t>(n), 7, h, 2));
    Vec3f nn = (b - a).cross(d - a);
    if (nn.norm() < 1e-9f) continue;
    nn.normalize();
    const float off = nn.dot(a);
    std::size_t in = 0;
    for (std::size_t i = 0; i < n; ++i) in += std::abs(nn.dot(c.point(i)) - off) < 0.008f;
    if (in > best) { best = in; bn = nn; bd = off; }
  }
  // Orient toward the camera (viewpoint 0): the camera is above the table.
  const Vec3f cam = c.viewpoints.empty() ? Vec3f::Zero() : c.viewpoints[0];
  if (bn.dot(cam) - bd < 0) { bn = -bn; bd = -bd; }
  std::vector<uint8_t> keep(n);
  for (std::size_t i = 0; i < n; ++i) keep[i] = bn.dot(c.point(i)) - bd > 0.01f;
  c.Compact(keep);
  Scene s;
  s.cloud = std::move(c);
  s.plane.normal_up = bn;
  s.plane.offset_m = bd;
  s.plane.valid = true;
  return s;
}

inline Scene LoadRealScene(const std::string& file, float voxel_m = 0.004f) {
  return FindAndRemovePlane(LoadRealCloud(file, voxel_m));
}

}  // namespace tongs::test
