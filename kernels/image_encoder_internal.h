// Internals shared by the encoder's reference (image_encoder.cc) and fast path
// (image_encoder_fast.cc): the random process of the shadow, which both must draw identically.
// Not a public header.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "geometry/random.h"
#include "geometry/types.h"
#include "kernels/image_encoder.h"

namespace tongs::encoder_detail {

inline constexpr int kSize = 60;
inline constexpr int kPlane = kSize * kSize;
/// GPD's fastrand() yields 15 bits; r = k / 32767, k in [0, 32767] (hand_set.cpp:263-266).
inline constexpr double kRandScale = 1.0 / 32767.0;
/// Index stream of the jitter draws, disjoint from the sample indices of the segment draws.
inline constexpr uint64_t kJitterStream = uint64_t{1} << 40;

/// RandomBits(seed, index, draw) with the first two mixing rounds hoisted: identical values.
struct DrawStream {
  uint64_t base;
  DrawStream(uint64_t seed, uint64_t index) : base(Mix64(Mix64(seed) ^ index)) {}
  uint64_t Bits(uint64_t draw) const { return Mix64(base ^ (draw * 0xD1B54A32D192ED03ull)); }
};

/// 64-bit words per neighbour: 4 draws of 15 bits per word.
inline int WordsPerPoint(int steps) { return (steps + 3) / 4; }

/// Shadow direction of one sample (GPD hand_set.cpp calculateShadow): L * unit(mean - viewpoint),
/// mean of the neighbourhood in double, summed in list order.
inline Vec3 ShadowVector(const CloudView& cloud, const uint32_t* nn, std::size_t n,
                         const Vec3& viewpoint, double length_m) {
  double sx = 0, sy = 0, sz = 0;
  for (std::size_t k = 0; k < n; ++k) {
    sx += static_cast<double>(cloud.x[nn[k]]);
    sy += static_cast<double>(cloud.y[nn[k]]);
    sz += static_cast<double>(cloud.z[nn[k]]);
  }
  const double inv_n = 1.0 / static_cast<double>(n);
  Vec3 v(sx * inv_n - viewpoint.x(), sy * inv_n - viewpoint.y(), sz * inv_n - viewpoint.z());
  const double norm = std::sqrt(v.x() * v.x() + v.y() * v.y() + v.z() * v.z());
  if (!(norm > 0)) return Vec3::Zero();
  return Vec3(length_m * v.x() / norm, length_m * v.y() / norm, length_m * v.z() / norm);
}

/// Voxel index of one shadow draw, GPD's ((p + r * vec) * (1 / voxel)).cast<int>() (truncation).
/// Written as separate roundings; both translation units compile with fp-contract off.
inline int VoxelOf(double p, double r, double vec, double inv_voxel) {
  const double t = p + r * vec;
  return static_cast<int>(t * inv_voxel);
}

/// 20-bit two's-complement packing of a voxel (unique for |index| < 2^19, i.e. 1.5 km at 3 mm).
inline uint64_t VoxelKey(int ix, int iy, int iz) {
  const uint64_t m = (uint64_t{1} << 20) - 1;
  return ((static_cast<uint64_t>(ix) & m) << 40) | ((static_cast<uint64_t>(iy) & m) << 20) |
         (static_cast<uint64_t>(iz) & m);
}

/// Standard normal from counter-based bits: Marsaglia-Tsang ziggurat (128 layers, Doornik's
/// ZIGNOR form), exact N(0,1) up to 53-bit uniforms; clamped to [-clamp, clamp]. Draw j of the
/// ziggurat uses bits (stream, 8 * key + j); the clamp bounds how far a voxel's point moves,
/// which makes the box restriction of the fast path exact. Costs ~one table lookup (98.8%).
double ZigguratNormal(const DrawStream& stream, uint64_t key, double clamp);

/// Ziggurat layer table (x[0] = V / f(R), x[1] = R, ..., x[128] = 0; ratio[i] = x[i+1] / x[i]).
struct ZigTables {
  static constexpr int kN = 128;
  static constexpr double kR = 3.442619855899;
  static constexpr double kV = 9.91256303526217e-3;
  double x[kN + 1];
  double ratio[kN];
  ZigTables();
};
const ZigTables& ZigTablesInstance();

/// ZigguratNormal's first-attempt fast path inlined (98.8% of draws); identical results.
inline double ZigguratNormalFast(const ZigTables& z, const DrawStream& stream, uint64_t key, double clamp) {
  const uint64_t bits = stream.Bits(key * 8);
  const int layer = static_cast<int>(bits & 127);
  const double u = 2.0 * (static_cast<double>(bits >> 11) * 0x1.0p-53) - 1.0;
  if (std::fabs(u) < z.ratio[layer]) {
    const double xv = u * z.x[layer];
    return xv < -clamp ? -clamp : (xv > clamp ? clamp : xv);
  }
  return ZigguratNormal(stream, key, clamp);
}

}  // namespace tongs::encoder_detail
