// Shared by the grouped SOR and normal kernels (internal: included by geometry/*.cc only): the
// x86 intrinsics set-up, and the block of points one SpatialIndex gather copies into contiguous
// columns for a group of queries.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "geometry/spatial_index.h"

#if defined(__x86_64__) || defined(_M_X64)
#include <immintrin.h>

#include "geometry/simd_avx2.h"
#define TONGS_GEOMETRY_X86 1
// GCC 12's avx512fintrin.h builds _mm512_undefined_*() from self-initialised variables, which
// -Wuninitialized reports at every inlined use: a header false positive.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#else
#define TONGS_GEOMETRY_X86 0
#endif

namespace tongs {

/// Up to kCap gathered points, with 16 floats of slack behind each column so that a kernel may
/// load one whole vector past the last point.
template <std::size_t kCap>
struct alignas(64) PointBlock {
  static constexpr std::size_t kCapacity = kCap;
  float x[kCap + 16];
  float y[kCap + 16];
  float z[kCap + 16];
  std::size_t n = 0;
  bool overflow = false;  ///< a run did not fit: the block is incomplete

  /// Empties the block and returns the run callback of SpatialIndex::ForEachRun and
  /// ForEachRunInBox that fills it, in the order the runs come; once a run would not fit it sets
  /// `overflow` and appends nothing more.
  auto Gather() {
    n = 0;
    overflow = false;
    return [this](const float* px, const float* py, const float* pz, std::size_t rb, std::size_t re) {
      const std::size_t len = re - rb;
      if (overflow || n + len > kCap) {
        overflow = true;
        return;
      }
      std::memcpy(x + n, px + rb, len * sizeof(float));
      std::memcpy(y + n, py + rb, len * sizeof(float));
      std::memcpy(z + n, pz + rb, len * sizeof(float));
      n += len;
    };
  }
};

/// The group of queries that starts at order[g]: the consecutive points order[g..ge) (ge <= e,
/// at most max_group of them) while their bounding box spans at most extent_x along x and
/// extent_yz along y and z. Returns ge; lo and hi are the box.
inline std::size_t GreedyGroup(const float* x, const float* y, const float* z, const uint32_t* order, std::size_t g,
                               std::size_t e, std::size_t max_group, float extent_x, float extent_yz, float lo[3],
                               float hi[3]) {
  const uint32_t i0 = order[g];
  lo[0] = hi[0] = x[i0];
  lo[1] = hi[1] = y[i0];
  lo[2] = hi[2] = z[i0];
  std::size_t ge = g + 1;
  for (; ge < e && ge - g < max_group; ++ge) {
    const uint32_t i = order[ge];
    const float p[3] = {x[i], y[i], z[i]};
    float nlo[3], nhi[3];
    for (int a = 0; a < 3; ++a) {
      nlo[a] = std::min(lo[a], p[a]);
      nhi[a] = std::max(hi[a], p[a]);
    }
    if (nhi[0] - nlo[0] > extent_x || nhi[1] - nlo[1] > extent_yz || nhi[2] - nlo[2] > extent_yz) break;
    std::copy(nlo, nlo + 3, lo);
    std::copy(nhi, nhi + 3, hi);
  }
  return ge;
}

/// Gathers the indexed points of the box [lo - reach, hi + reach] into `block`: a superset of
/// them (whole runs), in ascending stored position.
template <std::size_t kCap>
void GatherBox(const SpatialIndex& index, const float lo[3], const float hi[3], float reach, PointBlock<kCap>& block) {
  index.ForEachRunInBox(Vec3f(lo[0] - reach, lo[1] - reach, lo[2] - reach),
                        Vec3f(hi[0] + reach, hi[1] + reach, hi[2] + reach), block.Gather());
}

}  // namespace tongs
