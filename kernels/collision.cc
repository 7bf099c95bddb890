#include "kernels/collision.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "geometry/error.h"
#include "geometry/simd.h"
#include "kernels/candidate_batch.h"
#include "kernels/collision_internal.h"
#include "kernels/sampler.h"

namespace tongs {

namespace {
std::atomic<CollisionIsa> g_isa_cap{CollisionIsa::kAvx512};

CollisionIsa DetectCollisionIsa() {
#if defined(__x86_64__)
  if (!__builtin_cpu_supports("popcnt")) return CollisionIsa::kPortable;
  if (__builtin_cpu_supports("avx512f")) return CollisionIsa::kAvx512;
  if (__builtin_cpu_supports("avx2")) return CollisionIsa::kAvx2;
#endif
  return CollisionIsa::kPortable;
}
}  // namespace

void CapCollisionIsaForTest(CollisionIsa max) { g_isa_cap.store(max); }
void ForcePortableCollisionForTest(bool portable) {
  CapCollisionIsaForTest(portable ? CollisionIsa::kPortable : CollisionIsa::kAvx512);
}

CollisionIsa CpuCollisionIsa() {
  static const CollisionIsa cpu = DetectCollisionIsa();
  return std::min(cpu, g_isa_cap.load(std::memory_order_relaxed));
}

void CollisionConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(depth_step_m > 0 && std::isfinite(depth_step_m), prefix, "depth_step_m must be > 0, got ",
              depth_step_m);
  TONGS_CHECK(std::isfinite(plane_clearance_m), prefix, "plane_clearance_m must be finite, got ",
              plane_clearance_m);
}

HandSearchParams MakeHandSearchParams(const GripperConfig& gripper, const GridSearchConfig& grid,
                                      const CollisionConfig& collision, const AntipodalConfig& antipodal) {
  HandSearchParams p;
  const HandGeometry& h = gripper.hand;
  p.hand = h;
  p.antipodal = antipodal;
  p.depth_mode = collision.depth_mode;
  p.check_plane = collision.check_support_plane;
  p.plane_clearance_m = static_cast<float>(collision.plane_clearance_m);
  p.half_height_m = static_cast<float>(h.height_m);
  p.depth_m = static_cast<float>(h.depth_m);
  p.num_fingers = std::clamp(grid.num_finger_placements, 1, HandSearchParams::kMaxFingers);

  // Depth steps: GPD finger_hand.cpp deepenHand: for (d = init + step; d <= depth; d += step),
  // in double, so the last step is 0.05999999999999999 for the default hand.
  int k = 0;
  double t = h.init_bite_m;
  p.top_d[k++] = t;
  for (t = h.init_bite_m + collision.depth_step_m; t <= h.depth_m && k < HandSearchParams::kMaxSteps;
       t += collision.depth_step_m)
    p.top_d[k++] = t;
  p.num_steps = k;
  for (int i = 0; i < k; ++i) {
    p.top[i] = static_cast<float>(p.top_d[i]);
    p.bottom[i] = static_cast<float>(p.top_d[i] - h.depth_m);
  }

  // Query ball. GPD (hand_search.cpp): max(outer - fw, depth, height / 2). Covering radius: the
  // farthest corner of any finger / closing box over all placements and depth steps.
  const double gpd_reach = std::max({h.outer_diameter_m - h.finger_width_m, h.depth_m, h.height_m / 2.0});
  const double max_x = std::max(std::abs(h.init_bite_m - h.depth_m), std::abs(p.top_d[k - 1]));
  const double max_y = std::max(h.outer_diameter_m - h.finger_width_m, h.outer_diameter_m);
  const double cover = std::sqrt(max_x * max_x + max_y * max_y + h.height_m * h.height_m);
  p.reach_m = static_cast<float>(collision.cover_hand_volume ? cover : gpd_reach);

  for (int j = 0; j < p.num_fingers; ++j) {
    const double o = FingerPlacementOffset(h, j, p.num_fingers);
    const HandVolumes v = MakeHandVolumes(h, o, h.init_bite_m, p.reach_m);
    p.offset[j] = o;
    p.left_lo[j] = v.left_finger.lo[1];
    p.left_hi[j] = v.left_finger.hi[1];
    p.right_lo[j] = v.right_finger.lo[1];
    p.right_hi[j] = v.right_finger.hi[1];
    p.close_lo[j] = v.closing.lo[1];
    p.close_hi[j] = v.closing.hi[1];
    // GPD: center = (left + right) / 2 of the closing region, in double.
    const double left = (o - h.outer_diameter_m + h.finger_width_m) + h.finger_width_m;
    p.center[j] = 0.5 * (left + o);
  }

  // Finger-interval lookup (see HandSearchParams): valid when the placements of one side never
  // overlap (spacing > finger width), so that a narrow bin holds at most one interval end per side.
  p.lut_ok = false;
  const double spacing = p.num_fingers > 1 ? h.placement_span_m() / (p.num_fingers - 1) : 0.0;
  const int nb = HandSearchParams::kLutBins;
  if (p.num_fingers > 1 && spacing > h.finger_width_m * 1.01) {
    const double y0 = static_cast<double>(p.left_lo[0]) - 1e-3;
    const double y1 = static_cast<double>(p.right_hi[p.num_fingers - 1]) + 1e-3;
    const double w = (y1 - y0) / nb;
    const double eps = 1e-6;  // >> rounding of the float bin index, << any gap
    bool ok = w + 2 * eps < 0.5 * (spacing - h.finger_width_m);
    for (int side = 0; side < 2 && ok; ++side) {
      const float* lo = side == 0 ? p.left_lo : p.right_lo;
      const float* hi = side == 0 ? p.left_hi : p.right_hi;
      auto member = [&](double yv) {  // exact strict membership (float bounds), none = num_fingers
        for (int j = 0; j < p.num_fingers; ++j)
          if (yv > lo[j] && yv < hi[j]) return static_cast<int8_t>(j);
        return static_cast<int8_t>(p.num_fingers);
      };
      for (int kb = 0; kb < nb && ok; ++kb) {
        const double b0 = y0 + kb * w - eps, b1 = y0 + (kb + 1) * w + eps;
        int ends = 0;
        double e = 0;
        for (int j = 0; j < p.num_fingers; ++j)
          for (double v : {static_cast<double>(lo[j]), static_cast<double>(hi[j])})
            if (v >= b0 && v <= b1) { ++ends; e = v; }
        ok = ends <= 1;
        if (ends == 0) {
          p.lut_e[side][kb] = std::numeric_limits<float>::infinity();
          p.lut_a[side][kb] = p.lut_b[side][kb] = member(0.5 * (b0 + b1));
        } else {
          p.lut_e[side][kb] = static_cast<float>(e);  // e is a float bound: exact
          p.lut_a[side][kb] = member(0.5 * (b0 + e));
          p.lut_b[side][kb] = member(0.5 * (e + b1));
        }
      }
      p.lut_e[side][nb] = std::numeric_limits<float>::infinity();
      p.lut_a[side][nb] = p.lut_b[side][nb] = static_cast<int8_t>(p.num_fingers);
    }
    p.lut_ok = ok;
    p.lut_y0 = static_cast<float>(y0);
    p.lut_inv_w = static_cast<float>(1.0 / w);
    p.lut_n = nb;
  }
  p.isa = CpuCollisionIsa();
  // Finger bins: width = placement spacing, boundaries in the middle of the gaps between one
  // side's intervals. Verified in float exactly as the kernel computes the bin (sub, then mul;
  // both monotonic), at both ends of every interval: then every point of an interval falls in
  // its bin.
  p.bins_ok = false;
  if (p.num_fingers > 1 && p.num_fingers <= 16 && spacing > h.finger_width_m) {
    const double gap = spacing - h.finger_width_m;
    p.bin_inv_w = static_cast<float>(1.0 / spacing);
    p.bin_base[0] = static_cast<float>(static_cast<double>(p.left_lo[0]) - 0.5 * gap);
    p.bin_base[1] = static_cast<float>(static_cast<double>(p.right_lo[0]) - 0.5 * gap);
    bool ok = true;
    for (int side = 0; side < 2; ++side) {
      const float* lo = side == 0 ? p.left_lo : p.right_lo;
      const float* hi = side == 0 ? p.left_hi : p.right_hi;
      for (int j = 0; j < p.num_fingers; ++j)
        for (float v : {lo[j], hi[j]}) ok = ok && std::floor((v - p.bin_base[side]) * p.bin_inv_w) == static_cast<float>(j);
    }
    p.bins_ok = ok;
    // Right intervals in left bins: the placements are spaced `spacing` apart and the right
    // finger sits placement_span = outer - fw to the right of the left one, i.e. a whole number
    // of spacings for GPD's grid (nf - 1).
    const double shift = std::round((static_cast<double>(p.bin_base[1]) - p.bin_base[0]) * p.bin_inv_w);
    bool sok = ok && std::abs(shift) < 64;
    for (int j = 0; j < p.num_fingers && sok; ++j)
      for (float v : {p.right_lo[j], p.right_hi[j]})
        sok = sok && std::floor((v - p.bin_base[0]) * p.bin_inv_w) == static_cast<float>(j + static_cast<int>(shift));
    p.bins_shift_ok = sok;
    p.bin_shift = sok ? static_cast<int>(shift) : 0;
  }
  // Same expression as AntipodalGrasp's cos_f.
  const double cos_f = std::cos(antipodal.friction_angle_deg * 3.14159265358979323846 / 180.0);
  p.label_ny_left = detail::FloatAbove(-cos_f);
  p.label_ny_right = detail::FloatBelow(cos_f);
  return p;
}

HandAxes ToHandAxes(const Mat3& R) {
  HandAxes a;
  for (int r = 0; r < 3; ++r) {
    a.a[r] = static_cast<float>(R(r, 0));
    a.b[r] = static_cast<float>(R(r, 1));
    a.c[r] = static_cast<float>(R(r, 2));
  }
  return a;
}

HandPlane MakeHandPlane(const HandSearchParams& p, const SupportPlane& plane, const HandAxes& R, const Vec3f& s) {
  HandPlane hp;
  if (!p.check_plane || !plane.valid) return hp;
  hp.active = true;
  hp.h0 = plane.Height(s.x(), s.y(), s.z());
  const float nx = plane.normal_up.x(), ny = plane.normal_up.y(), nz = plane.normal_up.z();
  hp.g[0] = R.a[0] * nx + R.a[1] * ny + R.a[2] * nz;
  hp.g[1] = R.b[0] * nx + R.b[1] * ny + R.b[2] * nz;
  hp.g[2] = R.c[0] * nx + R.c[1] * ny + R.c[2] * nz;
  return hp;
}

using detail::AntipodalFlags;
using detail::ApproachDepth;
using detail::Dot;
using detail::MiddleOf;
using detail::PlaneHitsHand;

// Vector loops (GCC vector extensions: SSE2 pairs on the baseline target, AVX2 in the avx2 clone).
// They evaluate exactly the scalar expressions lane by lane (no FMA: the clones do not enable it),
// so results are bit-identical to the scalar reference on every target.
// The helpers below take/return 32-byte vectors by value; they are always inlined, so the ABI
// note GCC gives for non-AVX callers (-Wpsabi) does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"
namespace {
typedef float V8 __attribute__((vector_size(32)));
[[gnu::always_inline]] inline V8 Load8(const float* p) {
  V8 v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
[[gnu::always_inline]] inline void Store8(float* p, const V8& v) { std::memcpy(p, &v, sizeof(v)); }
[[gnu::always_inline]] inline V8 Splat(float f) { return V8{f, f, f, f, f, f, f, f}; }

// z[i] = c . d_i for all i.
TONGS_TARGET_CLONES("avx2", "default") void AxisCoords(const float* __restrict c, const float* __restrict dx,
                                                                  const float* __restrict dy,
                                                                  const float* __restrict dz, std::size_t n,
                                                                  float* __restrict z) {
  const V8 c0 = Splat(c[0]), c1 = Splat(c[1]), c2 = Splat(c[2]);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) Store8(z + i, c0 * Load8(dx + i) + c1 * Load8(dy + i) + c2 * Load8(dz + i));
  for (; i < n; ++i) z[i] = Dot(c, dx[i], dy[i], dz[i]);
}

// x = a . d, y = b . d for all slab points; returns min x.
TONGS_TARGET_CLONES("avx2", "default") float HandCoords(const float* __restrict a, const float* __restrict b,
                                                                   const float* __restrict dx,
                                                                   const float* __restrict dy,
                                                                   const float* __restrict dz, std::size_t n,
                                                                   float* __restrict x, float* __restrict y) {
  const V8 a0 = Splat(a[0]), a1 = Splat(a[1]), a2 = Splat(a[2]);
  const V8 b0 = Splat(b[0]), b1 = Splat(b[1]), b2 = Splat(b[2]);
  V8 mn = Splat(std::numeric_limits<float>::infinity());
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const V8 vx = Load8(dx + i), vy = Load8(dy + i), vz = Load8(dz + i);
    const V8 xi = a0 * vx + a1 * vy + a2 * vz;
    Store8(x + i, xi);
    Store8(y + i, b0 * vx + b1 * vy + b2 * vz);
    mn = xi < mn ? xi : mn;
  }
  float m = std::numeric_limits<float>::infinity();
  for (int k = 0; k < 8; ++k) m = mn[k] < m ? mn[k] : m;
  for (; i < n; ++i) {
    const float xi = Dot(a, dx[i], dy[i], dz[i]);
    x[i] = xi;
    y[i] = Dot(b, dx[i], dy[i], dz[i]);
    m = xi < m ? xi : m;
  }
  return m;
}
}  // namespace
// (No pop: GCC reports -Wpsabi for the clones at the end of the translation unit.)

std::size_t GatherBallRun(const HandSearchParams& p, const float* px, const float* py, const float* pz,
                          const uint32_t* pidx, std::size_t b, std::size_t e, const Vec3f& s, float r2, float lrf_r2,
                          float* dx, float* dy, float* dz, uint32_t* idx, std::size_t m, uint32_t* lrf,
                          std::size_t* nl) {
  const float sv[3] = {s.x(), s.y(), s.z()};
#if defined(__x86_64__)
  if (p.isa == CollisionIsa::kAvx512)
    return detail::GatherBallRunAvx512(px, py, pz, pidx, b, e, sv, r2, lrf_r2, dx, dy, dz, idx, m, lrf, nl);
  if (p.isa == CollisionIsa::kAvx2)
    return detail::GatherBallRunAvx2(px, py, pz, pidx, b, e, sv, r2, lrf_r2, dx, dy, dz, idx, m, lrf, nl);
#endif
  std::size_t l = *nl;
  for (std::size_t j = b; j < e; ++j) {  // branch-free compaction
    const float ex = px[j] - sv[0], ey = py[j] - sv[1], ez = pz[j] - sv[2];
    const float d2 = ex * ex + ey * ey + ez * ez;  // SquaredDistance(p_j, s)
    dx[m] = ex;
    dy[m] = ey;
    dz[m] = ez;
    idx[m] = pidx[j];
    lrf[l] = pidx[j];
    l += (d2 <= r2) & (d2 <= lrf_r2);
    m += d2 <= r2;
  }
  *nl = l;
  return m;
}

std::size_t CropToSlab(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* z, float* sdx,
                       float* sdy, float* sdz, uint32_t* sidx) {
#if defined(__x86_64__)
  if (p.isa == CollisionIsa::kAvx512) return detail::CropToSlabAvx512(p, c, nb, sdx, sdy, sdz, sidx);
  if (p.isa == CollisionIsa::kAvx2) return detail::CropToSlabAvx2(p, c, nb, sdx, sdy, sdz, sidx);
#endif
  const float h = p.half_height_m, nh = -p.half_height_m;
  AxisCoords(c, nb.dx, nb.dy, nb.dz, nb.n, z);
  std::size_t m = 0;
  for (std::size_t i = 0; i < nb.n; ++i) {
    sdx[m] = nb.dx[i];
    sdy[m] = nb.dy[i];
    sdz[m] = nb.dz[i];
    sidx[m] = nb.idx[i];
    m += (z[i] > nh && z[i] < h) ? 1 : 0;  // branch-free compaction
  }
  return m;
}

HandResult EvaluateHand(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab, const float* cnx,
                        const float* cny, const float* cnz, const HandPlane& plane, const HandScratch& sc) {
#if defined(__x86_64__)
  if (p.isa == CollisionIsa::kAvx512) return detail::EvaluateHandAvx512(p, R, slab, cnx, cny, cnz, plane, sc);
  if (p.isa == CollisionIsa::kAvx2) return detail::EvaluateHandAvx2(p, R, slab, cnx, cny, cnz, plane, sc);
#endif
  HandResult res;
  const std::size_t n = slab.n;
  if (n == 0) return res;
  float* __restrict x = sc.x;
  float* __restrict y = sc.y;
  // Pass 1: hand-frame approach / binormal coordinates and the lowest approach coordinate.
  const float min_x = HandCoords(R.a, R.b, slab.dx, slab.dy, slab.dz, n, x, y);
  const float t0 = p.top[0];
  if (min_x < p.bottom[0]) {  // palm collides at the initial bite: the whole orientation fails
    res.flags = cand::kCollides;
    return res;
  }
  if (!(min_x < t0)) return res;  // nothing below the fingertips: no grasp

  // Pass 2: per placement, the lowest approach coordinate of a point inside either finger, through
  // the interval lookup (exact strict test only in bins that straddle an interval's end).
  const int nf = p.num_fingers;
  float fmin[HandSearchParams::kMaxFingers];
  for (int j = 0; j < nf; ++j) fmin[j] = std::numeric_limits<float>::infinity();
  const float x_cut = p.top[p.num_steps - 1];
  if (p.lut_ok) {
    // Branch-free: every point updates one slot per side (slot nf = none), left and right in
    // separate arrays so the two store-to-load chains are independent.
    float fl[HandSearchParams::kMaxFingers + 1], fr[HandSearchParams::kMaxFingers + 1];
    for (int j = 0; j <= nf; ++j) fl[j] = fr[j] = std::numeric_limits<float>::infinity();
    const float y0 = p.lut_y0, inv_w = p.lut_inv_w, nbins = static_cast<float>(p.lut_n);
    const int dump = p.lut_n;
    const float* le = p.lut_e[0];
    const float* re = p.lut_e[1];
    const int8_t *la = p.lut_a[0], *lb = p.lut_b[0], *ra = p.lut_a[1], *rb = p.lut_b[1];
    for (std::size_t i = 0; i < n; ++i) {
      const float xi = x[i], yi = y[i];
      const float u = (yi - y0) * inv_w;
      const bool in = (xi < x_cut) & (u >= 0.0f) & (u < nbins);
      const int k = in ? static_cast<int>(u) : dump;
      const int jl = yi > le[k] ? lb[k] : (yi < le[k] ? la[k] : nf);
      const int jr = yi > re[k] ? rb[k] : (yi < re[k] ? ra[k] : nf);
      fl[jl] = xi < fl[jl] ? xi : fl[jl];
      fr[jr] = xi < fr[jr] ? xi : fr[jr];
    }
    for (int j = 0; j < nf; ++j) fmin[j] = fl[j] < fr[j] ? fl[j] : fr[j];
  } else {
    for (std::size_t i = 0; i < n; ++i) {
      const float xi = x[i], yi = y[i];
      if (!(xi < x_cut)) continue;
      for (int j = 0; j < nf; ++j)
        if (((yi > p.right_lo[j] && yi < p.right_hi[j]) || (yi > p.left_lo[j] && yi < p.left_hi[j])) && xi < fmin[j])
          fmin[j] = xi;
    }
  }
  int feasible[HandSearchParams::kMaxFingers];
  int count = 0;
  for (int j = 0; j < nf; ++j)
    if (!(fmin[j] < t0) && !PlaneHitsHand(p, plane, j, 0)) feasible[count++] = j;
  if (count == 0) {
    res.flags = cand::kCollides;
    return res;
  }
  const int jm = MiddleOf(feasible, count);
  const float cl_lo = p.close_lo[jm], cl_hi = p.close_hi[jm];

  // Closing-interval points (y strictly between the fingers), for depth counts and the region.
  float* __restrict cx = sc.cx;
  uint32_t* __restrict cidx = sc.cidx;
  std::size_t m = 0;
  for (std::size_t i = 0; i < n; ++i) {  // branch-free compaction
    const float yi = y[i];
    cx[m] = x[i];
    cidx[m] = static_cast<uint32_t>(i);
    m += (yi > cl_lo) & (yi < cl_hi) & (x[i] < x_cut);
  }
  auto closing_count = [&](int k) {
    const float b = p.bottom[k], t = p.top[k];
    uint32_t c = 0;
    for (std::size_t q = 0; q < m; ++q) c += (cx[q] > b && cx[q] < t) ? 1u : 0u;
    return c;
  };

  // Approach depth: GPD deepens while the chosen placement stays free; HCR'18 §3.2.4 also stops
  // when a step brings no new point into the closing region.
  const int k = ApproachDepth(p, plane, jm, min_x, fmin[jm], closing_count, res);

  // Closing region at the final depth: count, width and (hand-frame) points for the label.
  const float b = p.bottom[k], t = p.top[k];
  float ymin = std::numeric_limits<float>::infinity(), ymax = -std::numeric_limits<float>::infinity();
  uint32_t c = 0;
  for (std::size_t q = 0; q < m; ++q) {
    if (cx[q] > b && cx[q] < t) {
      const float yi = y[cidx[q]];
      ymin = yi < ymin ? yi : ymin;
      ymax = yi > ymax ? yi : ymax;
      cidx[c++] = cidx[q];
    }
  }
  res.closing_count = c;
  if (c == 0) return res;  // empty closing region: not a grasp (not a collision either)
  res.width_m = ymax - ymin;
  res.flags = cand::kValid;

  // Antipodal label over the closing region, normals and points in the hand frame.
  float *lx = sc.label[0], *ly = sc.label[1], *lz = sc.label[2];
  float *lnx = sc.label[3], *lny = sc.label[4], *lnz = sc.label[5];
  for (uint32_t q = 0; q < c; ++q) {
    const uint32_t i = cidx[q];
    lx[q] = x[i];
    ly[q] = y[i];
    lz[q] = Dot(R.c, slab.dx[i], slab.dy[i], slab.dz[i]);
    const uint32_t ci = slab.idx[i];
    lnx[q] = Dot(R.a, cnx[ci], cny[ci], cnz[ci]);
    lny[q] = Dot(R.b, cnx[ci], cny[ci], cnz[ci]);
    lnz[q] = Dot(R.c, cnx[ci], cny[ci], cnz[ci]);
  }
  res.flags |= AntipodalFlags(AntipodalGrasp(p.antipodal, lx, ly, lz, lnx, lny, lnz, c));
  return res;
}

HandResult EvaluateHandReference(const HandSearchParams& p, const HandAxes& R, const Vec3f& s, const CloudView& cloud,
                                 const HandPlane& plane) {
  // Every point of the cloud in the query ball, in the hand frame.
  struct P {
    float x, y, z, nx, ny, nz;
  };
  std::vector<P> pts;
  const float r2 = p.reach_m * p.reach_m;
  for (std::size_t i = 0; i < cloud.n; ++i) {
    const float dx = cloud.x[i] - s.x(), dy = cloud.y[i] - s.y(), dz = cloud.z[i] - s.z();
    if (!(dx * dx + dy * dy + dz * dz <= r2)) continue;
    P q;
    q.x = Dot(R.a, dx, dy, dz);
    q.y = Dot(R.b, dx, dy, dz);
    q.z = Dot(R.c, dx, dy, dz);
    q.nx = Dot(R.a, cloud.nx[i], cloud.ny[i], cloud.nz[i]);
    q.ny = Dot(R.b, cloud.nx[i], cloud.ny[i], cloud.nz[i]);
    q.nz = Dot(R.c, cloud.nx[i], cloud.ny[i], cloud.nz[i]);
    pts.push_back(q);
  }
  auto any_in = [&](const HandBox& box) {
    for (const P& q : pts)
      if (box.ContainsOpen(q.x, q.y, q.z)) return true;
    return false;
  };
  auto volumes = [&](int j, int k) { return MakeHandVolumes(p.hand, p.offset[j], p.top_d[k], p.reach_m); };
  // Placement j is feasible at step k: palm and both fingers free, something below the tips,
  // hand boxes above the support plane (GPD finger_hand.cpp evaluateFingers).
  auto feasible = [&](int j, int k) {
    const HandVolumes v = volumes(j, k);
    HandBox below_top = v.palm;
    below_top.hi[0] = v.left_finger.hi[0];
    return !any_in(v.palm) && any_in(below_top) && !any_in(v.left_finger) && !any_in(v.right_finger) &&
           !PlaneHitsHand(p, plane, j, k);
  };
  auto closing = [&](int j, int k) {
    const HandBox cb = volumes(j, k).closing;
    uint32_t c = 0;
    for (const P& q : pts) c += cb.ContainsOpen(q.x, q.y, q.z) ? 1u : 0u;
    return c;
  };

  HandResult res;
  int list[HandSearchParams::kMaxFingers];
  int count = 0;
  for (int j = 0; j < p.num_fingers; ++j)
    if (feasible(j, 0)) list[count++] = j;
  if (count == 0) {
    // A collision unless simply nothing lies below the fingertips (then: no grasp, no collision).
    const HandVolumes v = volumes(0, 0);
    HandBox below_top = v.palm;  // the palm's half space extended to the fingertips
    below_top.hi[0] = v.left_finger.hi[0];
    res.flags = any_in(below_top) ? cand::kCollides : 0;
    return res;
  }
  const int jm = MiddleOf(list, count);
  int k = 0;
  uint32_t cnt = closing(jm, 0);
  for (int kk = 1; kk < p.num_steps; ++kk) {
    if (!feasible(jm, kk)) break;
    if (p.depth_mode == DepthMode::kConservative) {
      const uint32_t c = closing(jm, kk);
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
  const HandBox cb = volumes(jm, k).closing;
  std::vector<float> lx, ly, lz, lnx, lny, lnz;
  for (const P& q : pts) {
    if (!cb.ContainsOpen(q.x, q.y, q.z)) continue;
    lx.push_back(q.x);
    ly.push_back(q.y);
    lz.push_back(q.z);
    lnx.push_back(q.nx);
    lny.push_back(q.ny);
    lnz.push_back(q.nz);
  }
  res.closing_count = static_cast<uint32_t>(lx.size());
  if (lx.empty()) return res;
  const auto [mn, mx] = std::minmax_element(ly.begin(), ly.end());
  res.width_m = *mx - *mn;
  res.flags = cand::kValid | AntipodalFlags(AntipodalGrasp(p.antipodal, lx.data(), ly.data(), lz.data(), lnx.data(),
                                                           lny.data(), lnz.data(), lx.size()));
  return res;
}

}  // namespace tongs
