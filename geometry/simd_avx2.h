// AVX2 building blocks shared by the geometry kernels (internal: included by x86 .cc files only).
#pragma once

#include <immintrin.h>

#include <array>
#include <cstdint>

namespace tongs {

// vcompressps for 8 lanes, which AVX2 lacks: for each 8-bit mask, the indices of its set lanes in
// order, packed 4 bits each (lane indices need 3), the unused tail zero.
constexpr std::array<uint32_t, 256> MakeCompressTable8() {
  std::array<uint32_t, 256> t{};
  for (uint32_t m = 0; m < 256; ++m) {
    uint32_t packed = 0, k = 0;
    for (uint32_t l = 0; l < 8; ++l)
      if (m & (1u << l)) packed |= l << (4 * k++);
    t[m] = packed;
  }
  return t;
}
inline constexpr std::array<uint32_t, 256> kCompressTable8 = MakeCompressTable8();

/// The permutation that moves the lanes set in `mask` (8 bits) to the front, in order:
/// _mm256_permutevar8x32_ps(v, CompressIndices8(mask)) then stores them as vcompressps would.
__attribute__((target("avx2"))) inline __m256i CompressIndices8(unsigned mask) {
  const __m256i packed = _mm256_set1_epi32(static_cast<int32_t>(kCompressTable8[mask]));
  return _mm256_and_si256(_mm256_srlv_epi32(packed, _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28)),
                          _mm256_set1_epi32(7));
}

}  // namespace tongs
