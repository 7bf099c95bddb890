// Internal to kernels/collision*.cc: the scalar helpers every collision path shares, and the
// AVX-512 and AVX2 fast paths (collision_avx512.cc, collision_avx2.cc). Not a public header.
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

// Approach depth of the chosen placement jm, shared by every path: GPD deepens while the
// placement stays free (palm short of the nearest point min_x, fingertips short of the
// placement's nearest finger point finger_min, boxes clear of the plane); HCR'18 §3.2.4 also
// stops when a step brings no new point into the closing region. closing_count(k): the closing
// region's points at step k (called in the conservative mode only). Fills res's finger, step,
// top, bottom and centre and returns the step.
template <class ClosingCount>
inline int ApproachDepth(const HandSearchParams& p, const HandPlane& plane, int jm, float min_x, float finger_min,
                         ClosingCount&& closing_count, HandResult& res) {
  int k = 0;
  const bool conservative = p.depth_mode == DepthMode::kConservative;
  std::size_t cnt = conservative ? closing_count(0) : 0;
  for (int kk = 1; kk < p.num_steps; ++kk) {
    if (min_x < p.bottom[kk] || finger_min < p.top[kk] || PlaneHitsHand(p, plane, jm, kk)) break;
    if (conservative) {
      const std::size_t c = closing_count(kk);
      if (cnt > 0 && c <= cnt) break;
      cnt = c;
    }
    k = kk;
  }
  res.finger = static_cast<int8_t>(jm);
  res.step = static_cast<int8_t>(k);
  res.top_m = p.top[k];
  res.bottom_m = p.bottom[k];
  res.center_m = p.center[jm];
  return k;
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

// AVX-512 versions of GatherBallRun, CropToSlab and EvaluateHand (collision_avx512.cc): same
// contracts, same results bit for bit. Defined only on x86-64; called only when
// CpuCollisionIsa() == kAvx512.
std::size_t GatherBallRunAvx512(const float* px, const float* py, const float* pz, const uint32_t* pidx,
                                std::size_t b, std::size_t e, const float s[3], float r2, float lrf_r2, float* dx,
                                float* dy, float* dz, uint32_t* idx, std::size_t m, uint32_t* lrf, std::size_t* nl);
std::size_t CropToSlabAvx512(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* sdx,
                             float* sdy, float* sdz, uint32_t* sidx);
HandResult EvaluateHandAvx512(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab,
                              const float* nx, const float* ny, const float* nz, const HandPlane& plane,
                              const HandScratch& scratch);

// The AVX-512 pipeline with normal columns (ProcessSample; collision_avx512.cc).
struct PointColumns {  ///< points in the grid's sorted order, with their normals and cloud index
  const float *x, *y, *z, *nx, *ny, *nz;
  const uint32_t* idx;
};
struct BallColumns {  ///< output of the ball gather: d = p - s, normal, cloud index
  float *dx, *dy, *dz, *nx, *ny, *nz;
  uint32_t* idx;
};
struct BallView {  ///< a ball or slab: d = p - s and normals, n points
  const float *dx, *dy, *dz, *nx, *ny, *nz;
  std::size_t n;
};
struct SlabColumns {  ///< output of the crop: d, z = c.d, normals
  float *dx, *dy, *dz, *z, *nx, *ny, *nz;
};
/// GatherBallRun (collision.h) that also appends the normals.
std::size_t GatherBallRunNormalsAvx512(const PointColumns& pts, std::size_t b, std::size_t e, const float s[3],
                                       float r2, float lrf_r2, const BallColumns& out, std::size_t m, uint32_t* lrf,
                                       std::size_t* nl);
/// Ball gather and slab crop in one pass, for samples whose orientations all share one hand
/// axis c (GPD's 2D grid): appends to `out` at m the points j of the run with SquaredDistance(p_j,
/// s) <= r2 and |c . (p_j - s)| < half height (the same expressions as GatherBallRun and
/// CropToSlab, so the same slab), and counts the ball's points in *ball_n. Returns the new m.
std::size_t GatherSlabRunAvx512(const HandSearchParams& p, const PointColumns& pts, std::size_t b, std::size_t e,
                                const float s[3], float r2, const float c[3], const SlabColumns& out, std::size_t m,
                                std::size_t* ball_n);
/// Writes the n distinct values v[0, n) in ascending order to out (rank sort; for small n).
void SortIndicesAvx512(const uint32_t* v, std::size_t n, uint32_t* out);
/// CropToSlab (collision.h) that also writes z = c.d and the normals of the slab points.
std::size_t CropToSlabNormalsAvx512(const HandSearchParams& p, const float c[3], const BallView& ball,
                                    const SlabColumns& out);
/// EvaluateHand (collision.h) from normal columns. slab_z != nullptr: `pts` is the slab of R.c
/// with its z column (CropToSlabNormalsAvx512); nullptr: `pts` is the whole ball, cropped here.
/// Scratch: x, y, label[2], label[4].
HandResult EvaluateHandNormalsAvx512(const HandSearchParams& p, const HandAxes& R, const BallView& pts,
                                     const float* slab_z, const HandPlane& plane, const HandScratch& scratch);

// AVX2 versions of everything above (collision_avx2.cc, 8 lanes): same contracts, same results
// bit for bit. Defined only on x86-64; called only when CpuCollisionIsa() >= kAvx2.
std::size_t GatherBallRunAvx2(const float* px, const float* py, const float* pz, const uint32_t* pidx, std::size_t b,
                              std::size_t e, const float s[3], float r2, float lrf_r2, float* dx, float* dy, float* dz,
                              uint32_t* idx, std::size_t m, uint32_t* lrf, std::size_t* nl);
std::size_t CropToSlabAvx2(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* sdx,
                           float* sdy, float* sdz, uint32_t* sidx);
HandResult EvaluateHandAvx2(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab, const float* nx,
                            const float* ny, const float* nz, const HandPlane& plane, const HandScratch& scratch);
std::size_t GatherBallRunNormalsAvx2(const PointColumns& pts, std::size_t b, std::size_t e, const float s[3],
                                     float r2, float lrf_r2, const BallColumns& out, std::size_t m, uint32_t* lrf,
                                     std::size_t* nl);
std::size_t GatherSlabRunAvx2(const HandSearchParams& p, const PointColumns& pts, std::size_t b, std::size_t e,
                              const float s[3], float r2, const float c[3], const SlabColumns& out, std::size_t m,
                              std::size_t* ball_n);
void SortIndicesAvx2(const uint32_t* v, std::size_t n, uint32_t* out);
std::size_t CropToSlabNormalsAvx2(const HandSearchParams& p, const float c[3], const BallView& ball,
                                  const SlabColumns& out);
/// Chunk boxes of a ball (AVX2 pipeline): the axis-aligned bounding box of each chunk of
/// kBallChunk consecutive ball points (chunk q: points [q kBallChunk, min(n, (q + 1) kBallChunk))),
/// as columns lo[3], hi[3] of BallChunks(n) entries with room for PadToBlock(BallChunks(n)). A
/// hand whose slab or reach cannot meet a chunk's box skips the chunk (BallRangesAvx2): the
/// points it visits are a superset of those its passes keep, in the same order, so its results
/// do not change.
inline constexpr std::size_t kBallChunk = 32;
inline constexpr std::size_t BallChunks(std::size_t n) { return (n + kBallChunk - 1) / kBallChunk; }
struct ChunkBoxes {
  float *lo[3], *hi[3];
};
/// Point ranges [r[2 i], r[2 i + 1]) of a ball, ascending, chunk-aligned (count ranges).
struct BallRanges {
  const uint32_t* r;
  std::size_t count;
};
void ChunkBoxesAvx2(const BallView& ball, const ChunkBoxes& out);
/// Writes to r the ranges of the chunks of the n-point ball whose boxes may hold a point with
/// |Dot(c, d)| < half_height and, when a != nullptr, Dot(a, d) < x_cut = top[num_steps - 1]
/// (the float expressions of the crop and of pass 1, bounded over the box with a margin far above
/// their rounding); adjacent chunks merge into one range. Room: 2 BallChunks(n) entries. Returns
/// the range count.
std::size_t BallRangesAvx2(const HandSearchParams& p, const float c[3], const float* a, const ChunkBoxes& boxes,
                           std::size_t n, uint32_t* r);
/// CropToSlabNormalsAvx2 over the points of `ranges` only (BallRangesAvx2 with a == nullptr):
/// the same slab.
std::size_t CropToSlabNormalsRangesAvx2(const HandSearchParams& p, const float c[3], const BallView& ball,
                                        const BallRanges& ranges, const SlabColumns& out);
/// The cloud's points for the slab gather of GPD's 2D grid (GatherSlabChunksAvx2), built once
/// per frame: positions and normals in the grid's sorted order (idx unused), the boxes of every
/// kBallChunk consecutive points (chunks) and of every 8 consecutive chunks (groups), in cloud
/// coordinates. Box columns have room for PadToBlock of their count.
struct SlabSource {
  PointColumns pts;
  ChunkBoxes chunks, groups;
  std::size_t n;
};
/// Chunk and group boxes of src's n points (absolute coordinates; lanes past the last box are
/// left as they are: every reader masks them).
void SlabSourceBoxesAvx2(const SlabSource& src);
/// GatherSlabRunAvx2 over the whole of src, i.e. over the grid's runs of the ball in ascending
/// order (the same points in the same order): appends to `out` from 0 the points with
/// SquaredDistance(p, s) <= r2 and |Dot(c, p - s)| < half height, and adds the count of points
/// with SquaredDistance(p, s) <= r2 to *ball_n. A group or chunk whose box lies outside the ball
/// is skipped, one inside the ball that cannot meet the slab only counted (its box bounds, with
/// a margin far above their rounding). Returns the slab's size.
std::size_t GatherSlabChunksAvx2(const HandSearchParams& p, const SlabSource& src, const float s[3], float r2,
                                 const float c[3], const SlabColumns& out, std::size_t* ball_n);
/// Scratch: x, y, label[0] to label[5] (the label's viable points in label[0, 1, 3, 5]).
/// palm_hint (nullptr: none): a block start in `pts` tested first for the palm collision (any
/// value gives the same result); set to the block where this orientation found one. Reset it
/// when the points change. ranges (self-cropping form only, nullptr: the whole ball): pass 1
/// visits only these points of the ball (BallRangesAvx2 with R's axis c and approach a).
HandResult EvaluateHandNormalsAvx2(const HandSearchParams& p, const HandAxes& R, const BallView& pts,
                                   const float* slab_z, const HandPlane& plane, const HandScratch& scratch,
                                   std::size_t* palm_hint, const BallRanges* ranges = nullptr);

}  // namespace tongs::detail
