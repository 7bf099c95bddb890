#include "geometry/simd.h"

#include <atomic>

namespace tongs {
namespace {
std::atomic<bool> g_force_portable{false};
}  // namespace

bool GeometryUseAvx512() {
  if (g_force_portable.load(std::memory_order_relaxed)) return false;
#if defined(__x86_64__) || defined(_M_X64)
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  return has;
#else
  return false;
#endif
}

void ForcePortableGeometryForTest(bool portable) { g_force_portable.store(portable, std::memory_order_relaxed); }

}  // namespace tongs
