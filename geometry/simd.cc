#include "geometry/simd.h"

#include <algorithm>
#include <atomic>

namespace tongs {
namespace {
std::atomic<int> g_cap{static_cast<int>(GeometryIsa::kAvx512)};

GeometryIsa CpuIsa() {
#if defined(__x86_64__) || defined(_M_X64)
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl"))
    return GeometryIsa::kAvx512;
  if (__builtin_cpu_supports("avx2")) return GeometryIsa::kAvx2;
#endif
  return GeometryIsa::kPortable;
}
}  // namespace

GeometryIsa GeometryIsaLevel() {
  static const GeometryIsa cpu = CpuIsa();
  return static_cast<GeometryIsa>(std::min(static_cast<int>(cpu), g_cap.load(std::memory_order_relaxed)));
}

bool GeometryUseAvx512() { return GeometryIsaLevel() == GeometryIsa::kAvx512; }

void ForceGeometryIsaForTest(GeometryIsa max) { g_cap.store(static_cast<int>(max), std::memory_order_relaxed); }

void ForcePortableGeometryForTest(bool portable) {
  ForceGeometryIsaForTest(portable ? GeometryIsa::kPortable : GeometryIsa::kAvx512);
}

}  // namespace tongs
