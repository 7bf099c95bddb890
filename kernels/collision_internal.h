// Internal to kernels/collision*.cc: the scalar helpers both collision paths share, and the
// AVX-512 fast path (collision_avx512.cc). Not a public header.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "kernels/candidate_batch.h"
#include "kernels/collision.h"

namespace tongs::detail {

// Hand-frame coordinate of d along axis e: the ONE float expression every path uses
// (((e0 dx) + (e1 dy)) + (e2 dz), no FMA: the TUs that include this compile with
// -ffp-contract=off, see kernels/CMakeLists.txt).
inline float Dot(const float e[3], float dx, float dy, float dz) { return e[0] * dx + e[1] * dy + e[2] * dz; }

// Lowest point of a closed box [lo, hi] (hand frame) above the plane, separably per axis.
inline bool PlaneHitsBox(const HandPlane& hp, float clearance, float x0, float x1, float y0, float y1, float z0,
                         float z1) {
  const float m = hp.h0 + std::min(hp.g[0] * x0, hp.g[0] * x1) + std::min(hp.g[1] * y0, hp.g[1] * y1) +
                  std::min(hp.g[2] * z0, hp.g[2] * z1);
  return m < clearance;
}

// Physical boxes of placement j at depth step k (fingers over [bottom, top], palm body behind).
inline bool PlaneHitsHand(const HandSearchParams& p, const HandPlane& hp, int j, int k) {
  if (!hp.active) return false;
  const float h = p.half_height_m, t = p.top[k], b = p.bottom[k];
  const float palm_lo = static_cast<float>(p.top_d[k] - p.hand.depth_m - p.hand.palm_thickness_m);
  const float c = p.plane_clearance_m;
  return PlaneHitsBox(hp, c, b, t, p.left_lo[j], p.left_hi[j], -h, h) ||
         PlaneHitsBox(hp, c, b, t, p.right_lo[j], p.right_hi[j], -h, h) ||
         PlaneHitsBox(hp, c, palm_lo, b, p.left_lo[j], p.right_hi[j], -h, h);
}

inline int MiddleOf(const int* list, int count) { return list[(count + 1) / 2 - 1]; }  // ceil(c/2.0) - 1

// Antipodal flags from an AntipodalLabel.
inline uint8_t AntipodalFlags(AntipodalLabel l) {
  if (l == AntipodalLabel::kFull) return cand::kAntipodal | cand::kHalfAntipodal;
  if (l == AntipodalLabel::kHalf) return cand::kHalfAntipodal;
  return 0;
}

/// The least float >= v and the greatest float <= v (exact float forms of double thresholds).
inline float FloatAbove(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) < v) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}
inline float FloatBelow(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) > v) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}

/// True when this CPU runs the AVX-512 path (AVX-512F) and no test forced the portable one.
bool CpuHasAvx512Collision();

// AVX-512 versions of GatherBallRun, CropToSlab and EvaluateHand (collision_avx512.cc): same
// contracts, same results bit for bit. Defined only on x86-64; called only when
// CpuHasAvx512Collision().
std::size_t GatherBallRunAvx512(const float* px, const float* py, const float* pz, const uint32_t* pidx,
                                std::size_t b, std::size_t e, const float s[3], float r2, float lrf_r2, float* dx,
                                float* dy, float* dz, uint32_t* idx, std::size_t m, uint32_t* lrf, std::size_t* nl);
std::size_t CropToSlabAvx512(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* sdx,
                             float* sdy, float* sdz, uint32_t* sidx);
HandResult EvaluateHandAvx512(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab,
                              const float* nx, const float* ny, const float* nz, const HandPlane& plane,
                              const HandScratch& scratch);

}  // namespace tongs::detail
