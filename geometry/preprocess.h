// Preprocessing of one observed cloud (HCR'18 §3.1), in this order:
//   workspace crop -> voxel grid -> statistical outliers -> support plane (RANSAC) found and
//   removed -> normals + curvature oriented to the camera.
// HCR'18 §3.1: "we denoise the input clouds by voxelizing, remove outliers and clip the cloud
// around a defined region of interest. Notably, this last step removes the support surface";
// GPD (SPEC (b)): NaN removal -> workspace (strict) -> voxelize -> normals, no plane removal.
//
// One entry point, Preprocess(), with one config struct per step. Deterministic: bit-identical
// results with Backend::kSerial and Backend::kTbb at any thread count (fixed grains,
// index-keyed slots, ordered compaction, counter-based RNG). No heap allocation in steady state
// once the workspace has grown to the largest cloud (Reserve() does that up front).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/deadline.h"
#include "geometry/exec.h"
#include "geometry/normals.h"
#include "geometry/outliers.h"
#include "geometry/plane.h"
#include "geometry/spatial_index.h"
#include "geometry/voxel.h"

namespace tongs {

/// The workspace box in the base frame; points strictly inside are kept (GPD SPEC (b),
/// cloud.cpp:241-249 uses strict inequalities). Defaults: GPD's +-1 m cube.
struct WorkspaceConfig {
  bool enabled = true;  ///< crop at all
  float min_x = -1.0f, max_x = 1.0f;  ///< [m]
  float min_y = -1.0f, max_y = 1.0f;  ///< [m]
  float min_z = -1.0f, max_z = 1.0f;  ///< [m]
  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("min_x", min_x); v("max_x", max_x);
    v("min_y", min_y); v("max_y", max_y);
    v("min_z", min_z); v("max_z", max_z);
  }
  void Validate(std::string_view prefix) const;
  bool Contains(float x, float y, float z) const {
    return x > min_x && x < max_x && y > min_y && y < max_y && z > min_z && z < max_z;
  }
};

enum class PreprocessMode { kGpd, kImproved };
inline constexpr EnumEntry<PreprocessMode> kPreprocessModeNames[] = {{"gpd", PreprocessMode::kGpd},
                                                                     {"improved", PreprocessMode::kImproved}};

struct PreprocessConfig {
  WorkspaceConfig workspace;
  VoxelConfig voxel;
  OutlierConfig outliers;
  PlaneConfig plane;
  NormalsConfig normals;
  uint64_t seed = 0;  ///< RANSAC seed (hypothesis t draws RandomBelow(n, seed, t, k)) []
  template <class V>
  void VisitFields(V& v) {
    v("workspace", workspace);
    v("voxel", voxel);
    v("outliers", outliers);
    v("plane", plane);
    v("normals", normals);
    v("seed", seed);
  }
  void Validate(std::string_view prefix) const;
};

/// Defaults per mode: kGpd = GPD's pipeline (crop, voxel 3 mm, normals 3 cm; no outlier filter,
/// plane found for later use but not removed); kImproved = HCR'18 §3.1 (all steps, plane removed).
PreprocessConfig PreprocessConfigFor(PreprocessMode mode);

/// Wall time of each step of one call [ms]; 0 for a step disabled in the config (or not reached).
struct PreprocessTimes {
  double crop_ms = 0, voxel_ms = 0, outliers_ms = 0, plane_ms = 0, normals_ms = 0, total_ms = 0;
};

/// Point counts after each step.
struct PreprocessCounts {
  std::size_t input = 0, finite = 0, cropped = 0, voxelized = 0, inliers = 0, plane_removed = 0, output = 0;
};

struct PreprocessResult {
  PlaneFit plane;  ///< support plane (found flag, normal toward the camera, offset)
  bool stopped = false;  ///< the deadline passed first: the cloud is incomplete, use none of it
  PreprocessTimes times;
  PreprocessCounts counts;
};

/// Buffers of every step, grown once. After Preprocess(), `index` is a SpatialIndex over the
/// output cloud with cell normals.IndexCell() (valid when normals ran), reusable downstream.
struct PreprocessWorkspace {
  VoxelWorkspace voxel;
  OutlierWorkspace outliers;
  PlaneWorkspace plane;
  SpatialIndex index;
  std::vector<uint8_t> keep;
  /// Grows every buffer for clouds of up to max_points (threads: unused, kept for the API).
  void Reserve(const PreprocessConfig& config, std::size_t max_points, int threads = 1);
};

/// Runs the enabled steps on `cloud` in place (base frame; viewpoints[view_index] is each
/// point's camera). Points with a non-finite coordinate are dropped first. The caller validates
/// `config` once (config.Validate("preprocess.")); Preprocess checks only the cloud (view
/// indices) and throws tongs::Error(kInvalidInput) on a bad one. The deadline is checked
/// between the steps, between the passes of the voxel grid's sort and inside the outlier and
/// normal loops (per chunk of ~1,000 points), so a call returns within about one pass or chunk
/// of it, with `stopped` set.
PreprocessResult Preprocess(Cloud& cloud, const PreprocessConfig& config, const Executor& exec,
                            PreprocessWorkspace& ws, const Deadline& deadline = Deadline::Never());

/// Workspace crop alone: keeps points strictly inside the box (stable). Returns removed count.
std::size_t CropToWorkspace(Cloud& cloud, const WorkspaceConfig& config, const Executor& exec,
                            std::vector<uint8_t>& keep);

}  // namespace tongs
