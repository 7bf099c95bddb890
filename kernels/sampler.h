// Sample selection for candidate generation: GPD's uniform sampling and the attentional sampling
// of HCR'18 §3.2.1. Counter-based random numbers keyed by (seed, draw index) make the samples a pure
// function of (cloud, plane, config, seed). Kernels never throw; SampleIndices is the boundary.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/types.h"

namespace tongs {

/// The support plane {p : normal_up . p = offset_m} found by preprocessing (RANSAC, §3.1), with
/// its normal pointing away from the table (toward the objects). When no plane was found
/// (valid = false) the sampler measures height along the base z axis from the cloud's lowest
/// point, and the plane-dependent steps (projection §3.2.3, plane collision) are skipped.
struct SupportPlane {
  Vec3f normal_up{0.0f, 0.0f, 1.0f};  ///< unit normal, away from the support [base frame]
  float offset_m = 0.0f;              ///< plane: normal_up . p = offset_m [m]
  bool valid = false;                 ///< false: no plane found
  float Height(float x, float y, float z) const {
    return normal_up.x() * x + normal_up.y() * y + normal_up.z() * z - offset_m;
  }
};

enum class SamplingMode { kUniform, kAttentional };
inline constexpr EnumEntry<SamplingMode> kSamplingModeNames[] = {
    {"uniform", SamplingMode::kUniform},
    {"attentional", SamplingMode::kAttentional},
};

struct SamplerConfig {
  SamplingMode mode = SamplingMode::kUniform;  ///< GPD: uniform; HCR'18 §3.2.1: attentional
  int num_samples = 1000;          ///< samples per frame (GPD's code default 1000) []
  double zone_height_m = 0.06;     ///< "gripper height" of §3.2.1: height of p_b and p_t; the
                                   ///< presets use the finger length (a top grasp encloses at most
                                   ///< that much of an object's top) [m]
  double top_fraction = 0.6;       ///< share of samples from p_t when the cloud is tall (§3.2.1) []
  double tall_factor = 3.0;        ///< "tall" = height > tall_factor * zone_height (§3.2.1) []

  template <class V>
  void VisitFields(V& v) {
    v.Enum("mode", mode, kSamplingModeNames);
    v("num_samples", num_samples);
    v("zone_height_m", zone_height_m);
    v("top_fraction", top_fraction);
    v("tall_factor", tall_factor);
  }
  void Validate(std::string_view prefix) const;
};

/// Zone of a point for attentional sampling (§3.2.1, Fig. 2).
enum class SampleZone : uint8_t { kBottom = 0, kMiddle = 1, kTop = 2 };

/// Scratch for SampleIndices: one uint32 per cloud point (Reserve once).
struct SamplerWorkspace {
  std::vector<uint32_t> perm;   ///< partial Fisher-Yates permutation
  std::vector<uint32_t> top, middle;
  void Reserve(std::size_t cloud_points);
};

/// Draws min(num_samples, eligible) distinct point indices into `out` (capacity num_samples) and
/// returns how many. Uniform: without replacement over all points (GPD: pcl::RandomSample).
/// Attentional: zones by height above `plane` (or z above the lowest point when !plane.valid);
/// if the cloud's height exceeds tall_factor * zone_height, round(top_fraction * k) samples from
/// p_t and the rest from p_m (a zone with too few points gives its remainder to the other),
/// otherwise uniformly from p_t u p_m; p_b is never sampled. Draw d uses RandomBits(seed, d, ...).
/// Deterministic and serial (O(n)); no allocation once the workspace is reserved.
std::size_t SampleIndices(const SamplerConfig& config, const CloudView& cloud, const SupportPlane& plane,
                          uint64_t seed, SamplerWorkspace& ws, std::span<uint32_t> out);

/// Classification used by SampleIndices (exposed for tests): heights relative to the plane (or to
/// the lowest point), zone per point into `zones` (size cloud.n). Returns the cloud height [m].
float ClassifyZones(const SamplerConfig& config, const CloudView& cloud, const SupportPlane& plane,
                    std::span<SampleZone> zones);

}  // namespace tongs
