#include "kernels/sampler.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/error.h"
#include "geometry/random.h"

namespace tongs {

void SamplerConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(num_samples >= 1, prefix, "num_samples must be >= 1, got ", num_samples);
  TONGS_CHECK(zone_height_m > 0 && std::isfinite(zone_height_m), prefix, "zone_height_m must be > 0, got ",
              zone_height_m);
  TONGS_CHECK(top_fraction >= 0 && top_fraction <= 1, prefix, "top_fraction must be in [0, 1], got ", top_fraction);
  TONGS_CHECK(tall_factor >= 1 && std::isfinite(tall_factor), prefix, "tall_factor must be >= 1, got ",
              tall_factor);
}

void SamplerWorkspace::Reserve(std::size_t n) {
  perm.reserve(n);
  top.reserve(n);
  middle.reserve(n);
}

float ClassifyZones(const SamplerConfig& config, const CloudView& cloud, const SupportPlane& plane,
                    std::span<SampleZone> zones) {
  const std::size_t n = cloud.n;
  // Heights above the support plane, or above the lowest point along base z when there is none.
  float base = 0.0f;
  if (!plane.valid) {
    base = std::numeric_limits<float>::infinity();
    for (std::size_t i = 0; i < n; ++i) base = std::min(base, cloud.z[i]);
  }
  auto height = [&](std::size_t i) {
    return plane.valid ? plane.Height(cloud.x[i], cloud.y[i], cloud.z[i]) : cloud.z[i] - base;
  };
  float top = -std::numeric_limits<float>::infinity();
  for (std::size_t i = 0; i < n; ++i) top = std::max(top, height(i));
  const float g = static_cast<float>(config.zone_height_m);
  for (std::size_t i = 0; i < n; ++i) {
    const float h = height(i);
    // p_t: the top margin of one gripper height; p_b: one gripper height above the bottom
    // (HCR'18 §3.2.1, Fig. 2); p_t wins where they overlap (a cloud lower than 2 g).
    zones[i] = !(h >= 0.0f || h < 0.0f) ? SampleZone::kBottom
               : h >= top - g           ? SampleZone::kTop
               : h < g                  ? SampleZone::kBottom
                                        : SampleZone::kMiddle;
  }
  return n == 0 ? 0.0f : top;
}

namespace {
// Partial Fisher-Yates: k distinct elements of pool, draw d keyed by (seed, first_draw + d).
std::size_t DrawWithoutReplacement(std::vector<uint32_t>& pool, std::size_t k, uint64_t seed, uint64_t first_draw,
                                   uint32_t* out) {
  const std::size_t m = pool.size();
  k = std::min(k, m);
  for (std::size_t d = 0; d < k; ++d) {
    const std::size_t j = d + RandomBelow(static_cast<uint32_t>(m - d), seed, first_draw + d, 0);
    std::swap(pool[d], pool[j]);
    out[d] = pool[d];
  }
  return k;
}
}  // namespace

std::size_t SampleIndices(const SamplerConfig& config, const CloudView& cloud, const SupportPlane& plane,
                          uint64_t seed, SamplerWorkspace& ws, std::span<uint32_t> out) {
  const std::size_t n = cloud.n;
  const std::size_t k = std::min<std::size_t>(static_cast<std::size_t>(config.num_samples), out.size());
  if (n == 0 || k == 0) return 0;
  if (config.mode == SamplingMode::kUniform) {
    ws.perm.resize(n);
    for (std::size_t i = 0; i < n; ++i) ws.perm[i] = static_cast<uint32_t>(i);
    return DrawWithoutReplacement(ws.perm, k, seed, 0, out.data());
  }
  // Attentional (§3.2.1). Zones in one pass (heights recomputed; no per-point zone buffer).
  ws.top.clear();
  ws.middle.clear();
  ws.perm.resize(n);  // reused as the zone buffer
  auto* zones = reinterpret_cast<SampleZone*>(ws.perm.data());
  const float height = ClassifyZones(config, cloud, plane, std::span<SampleZone>(zones, n));
  for (std::size_t i = 0; i < n; ++i) {
    if (zones[i] == SampleZone::kTop) ws.top.push_back(static_cast<uint32_t>(i));
    else if (zones[i] == SampleZone::kMiddle) ws.middle.push_back(static_cast<uint32_t>(i));
  }
  if (height > config.tall_factor * config.zone_height_m) {
    std::size_t kt = static_cast<std::size_t>(std::lround(config.top_fraction * static_cast<double>(k)));
    std::size_t km = k - kt;
    // A zone with too few points gives the rest of its share to the other one.
    if (kt > ws.top.size()) { km += kt - ws.top.size(); kt = ws.top.size(); }
    if (km > ws.middle.size()) { kt = std::min(ws.top.size(), kt + (km - ws.middle.size())); km = ws.middle.size(); }
    const std::size_t a = DrawWithoutReplacement(ws.top, kt, seed, 0, out.data());
    const std::size_t b = DrawWithoutReplacement(ws.middle, km, seed, 1u << 30, out.data() + a);
    return a + b;
  }
  // Short cloud: uniformly over p_t u p_m (ascending index order before drawing).
  ws.top.insert(ws.top.end(), ws.middle.begin(), ws.middle.end());
  std::sort(ws.top.begin(), ws.top.end());
  return DrawWithoutReplacement(ws.top, k, seed, 0, out.data());
}

}  // namespace tongs
