// Collision test and approach depth of one hand orientation (GPD SPEC (b); HCR'18 §3.2.4).
//
// Formulation. Per sample, the points within `reach` of the sample are gathered once by an
// exact radius query (the BVH / grid / brute-force backends below all return the same set, with
// the same float predicate |p - s|^2 <= reach^2); every orientation of the sample is then decided
// from that set in the hand frame:
//   - only points strictly inside the hand slab |z| < height count (GPD point_list.cpp);
//   - palm: any slab point with x < bottom rejects the orientation (GPD finger_hand.cpp);
//   - fingers: placement j is free when no slab point with x < top lies strictly inside either
//     finger's y interval; one placement per orientation: the middle feasible one;
//   - support plane (improved mode): the physical boxes (fingers, palm_body of the gripper) must
//     stay `plane_clearance_m` above the support plane;
//   - approach depth: GPD deepens top from init_bite in steps of 0.005 (double accumulation)
//     while top <= depth, stopping at the first collision; HCR'18 §3.2.4's conservative criterion
//     also stops when a step brings no further point into the closing region;
//   - valid iff the closing region (bottom < x < top, y between the fingers) is non-empty; width =
//     extent of its points along y; antipodal label (antipodal.h).
// The fast path (EvaluateHand) reduces the slab to per-placement minima of x in one pass;
// EvaluateHandReference tests every cloud point against every box (gripper.h HandVolumes) at
// every depth step. Both use the same float expressions for hand-frame coordinates, so their
// decisions and depths are identical (tests/kernels/collision_test.cc). On CPUs with AVX-512F
// the fast path runs 16-lane passes instead (collision_avx512.cc), on CPUs with AVX2 8-lane ones
// (collision_avx2.cc), chosen once per batch through HandSearchParams::isa; GenerateCandidates
// runs either through one normal-column pipeline, with the same results bit for bit.
//
// Kernels never throw, print or allocate: buffers come from the caller.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/gripper.h"
#include "geometry/types.h"
#include "kernels/antipodal.h"
#include "kernels/grid_search.h"

namespace tongs {

/// How the per-sample neighbourhood is gathered. All give identical sets (exact predicate).
enum class NeighbourBackend { kEmbree, kGrid, kBruteForce };
inline constexpr EnumEntry<NeighbourBackend> kNeighbourBackendNames[] = {
    {"embree", NeighbourBackend::kEmbree},
    {"grid", NeighbourBackend::kGrid},
    {"brute_force", NeighbourBackend::kBruteForce},
};

enum class DepthMode { kDeepen, kConservative };
inline constexpr EnumEntry<DepthMode> kDepthModeNames[] = {
    {"deepen", DepthMode::kDeepen},              ///< GPD: deepen until collision
    {"conservative", DepthMode::kConservative},  ///< HCR'18 §3.2.4
};

/// Instruction-set level of the collision kernels: collision.cc (portable), collision_avx2.cc,
/// collision_avx512.cc. Every level gives the same results bit for bit.
enum class CollisionIsa : uint8_t { kPortable, kAvx2, kAvx512 };

struct CollisionConfig {
  NeighbourBackend backend = NeighbourBackend::kGrid;  ///< fastest measured (RESULTS_kernels_candidates.md)
  DepthMode depth_mode = DepthMode::kDeepen;           ///< GPD: deepen; improved: conservative
  double depth_step_m = 0.005;       ///< deepening step (hard-coded in GPD finger_hand.cpp) [m]
  bool cover_hand_volume = false;    ///< false: GPD's query radius max(s, depth, height/2) (misses
                                     ///< far finger corners); true: radius covering every hand box [m]
  bool check_support_plane = false;  ///< hand boxes must clear the support plane (improved mode)
  double plane_clearance_m = 0.0;    ///< required height of every hand box above the plane [m]
  bool keep_invalid = false;         ///< output every orientation of every sample (flags tell),
                                     ///< not only valid ones: for tests, ablations, training

  template <class V>
  void VisitFields(V& v) {
    v.Enum("backend", backend, kNeighbourBackendNames);
    v.Enum("depth_mode", depth_mode, kDepthModeNames);
    v("depth_step_m", depth_step_m);
    v("cover_hand_volume", cover_hand_volume);
    v("check_support_plane", check_support_plane);
    v("plane_clearance_m", plane_clearance_m);
    v("keep_invalid", keep_invalid);
  }
  void Validate(std::string_view prefix) const;
};

/// Everything EvaluateHand needs, precomputed once per config (MakeHandSearchParams).
struct HandSearchParams {
  static constexpr int kMaxFingers = 32;
  static constexpr int kMaxSteps = 64;
  HandGeometry hand;
  AntipodalConfig antipodal;
  DepthMode depth_mode = DepthMode::kDeepen;
  bool check_plane = false;
  float plane_clearance_m = 0.0f;
  float reach_m = 0.11f;       ///< query ball radius [m]
  float half_height_m = 0.02f;
  float depth_m = 0.06f;
  int num_fingers = 10;
  int num_steps = 10;          ///< depth steps: top[0] = init_bite ... top[num_steps-1] <= depth
  double offset[kMaxFingers];  ///< o_j
  float left_lo[kMaxFingers], left_hi[kMaxFingers], right_lo[kMaxFingers], right_hi[kMaxFingers];
  float close_lo[kMaxFingers], close_hi[kMaxFingers];  ///< closing-region y interval
  double center[kMaxFingers];  ///< (close_lo + close_hi) / 2 in double (GPD)
  double top_d[kMaxSteps];     ///< double accumulation as GPD
  float top[kMaxSteps], bottom[kMaxSteps];
  // Lookup of the finger intervals along y (fast path), one table per side. Bin k covers
  // [lut_y0 + k w, lut_y0 + (k+1) w) and holds at most one interval end e of that side: a point
  // of the bin lies in placement (y < e ? a : y > e ? b : none) of that side; no end: e = +inf.
  // Index num_fingers = none. Bin lut_n is the dump bin (out of range, beyond the fingertips).
  static constexpr int kLutBins = 512;
  bool lut_ok = false;         ///< false: intervals of one side overlap (e.g. 3F pinch): slow path
  float lut_y0 = 0, lut_inv_w = 0;
  int lut_n = 0;
  float lut_e[2][kLutBins + 1];
  int8_t lut_a[2][kLutBins + 1], lut_b[2][kLutBins + 1];
  /// Which passes run (AVX-512, AVX2 or portable): set by MakeHandSearchParams from the CPU
  /// (CpuCollisionIsa, capped by CapCollisionIsaForTest), once per batch. Same results on all.
  CollisionIsa isa = CollisionIsa::kPortable;
  /// Exact float forms of AntipodalGrasp's double normal tests (collision_avx512.cc Label):
  /// -n_y > cos(friction) iff n_y < label_ny_left; n_y > cos(friction) iff n_y > label_ny_right.
  float label_ny_left = 0, label_ny_right = 0;
  /// Finger bins (AVX-512 feasibility pass): side s's interval j holds exactly the points whose
  /// floor((y - bin_base[s]) * bin_inv_w) (float ops) is j, checked at both interval ends, so a
  /// point needs one exact membership test per side instead of one per placement. false: some
  /// interval does not fit its bin (overlapping placements) or num_fingers > 16.
  bool bins_ok = false;
  float bin_base[2] = {0, 0}, bin_inv_w = 0;
  /// With bins_ok: true when every right interval j also lies in left bin j + bin_shift (the
  /// left bin expression, checked at both interval ends like the bins), so one bin index gives a
  /// point's candidate placements on both sides (collision_avx2.cc FingerBinCandidates).
  bool bins_shift_ok = false;
  int bin_shift = 0;
};

/// Validates nothing (configs are validated by CandidateConfig::Validate).
HandSearchParams MakeHandSearchParams(const GripperConfig& gripper, const GridSearchConfig& grid,
                                      const CollisionConfig& collision, const AntipodalConfig& antipodal);

/// Support plane in one hand frame: height(p_hand) = h0 + g . p_hand (g = R^T n_up).
struct HandPlane {
  bool active = false;
  float h0 = 0.0f;
  float g[3] = {0, 0, 0};
};

/// The result of one orientation.
struct HandResult {
  uint8_t flags = 0;       ///< cand::kValid / kCollides / kAntipodal / kHalfAntipodal
  int8_t finger = -1;      ///< chosen placement, -1 when none
  int8_t step = -1;        ///< depth step of top
  uint32_t closing_count = 0;  ///< points in the closing region
  float top_m = 0, bottom_m = 0, width_m = 0;
  double center_m = 0;
};

/// Hand-frame axes as float columns (a = approach, b = binormal, c = axis).
struct HandAxes {
  float a[3], b[3], c[3];
};
HandAxes ToHandAxes(const Mat3& R);

/// The neighbourhood of one sample, relative to it (d = p - s), SoA, with the cloud index of each
/// point (normals are read from the cloud only for closing-region points). Columns padded to a
/// multiple of 8 floats (vector loops read, never use, the tail).
struct Neighbourhood {
  const float *dx, *dy, *dz;
  const uint32_t* idx;
  std::size_t n;
};

/// Scratch for EvaluateHand: each column has room for PadToBlock(slab points).
struct HandScratch {
  float *x, *y;     ///< hand-frame coordinates of the slab points
  float* cx;        ///< approach coordinates of the closing-interval points
  uint32_t* cidx;   ///< their slab indices
  float* label[6];  ///< closing-region points and normals (hand frame) for the antipodal label
};

/// Ball gather over one contiguous run [b, e) of point columns (px, py, pz) with point indices
/// pidx (SpatialIndex::ForEachRun): for every j with SquaredDistance(p_j, s) <= r2 (the index's
/// own predicate and float expression), appends d = p_j - s to (dx, dy, dz) and pidx[j] to idx at
/// position m, and pidx[j] to lrf at *nl when also d2 <= lrf_r2 (the local-frame ball). Returns
/// the new m (and advances *nl). Order is run order. Every output needs kSimdPad entries of room
/// past its final size (vector stores).
std::size_t GatherBallRun(const HandSearchParams& p, const float* px, const float* py, const float* pz,
                          const uint32_t* pidx, std::size_t b, std::size_t e, const Vec3f& s, float r2, float lrf_r2,
                          float* dx, float* dy, float* dz, uint32_t* idx, std::size_t m, uint32_t* lrf,
                          std::size_t* nl);

/// Crops `nb` to the slab |c . d| < half_height into (sdx, sdy, sdz, sidx) (capacity nb.n, padded);
/// returns the count. Shared by all orientations with the same hand axis. `z` is scratch (nb.n).
std::size_t CropToSlab(const HandSearchParams& p, const float c[3], const Neighbourhood& nb, float* z, float* sdx,
                       float* sdy, float* sdz, uint32_t* sidx);

/// Fast path: decides one orientation from the slab points (already cropped with R's axis).
/// (nx, ny, nz): the cloud's normal columns, indexed by slab.idx.
HandResult EvaluateHand(const HandSearchParams& p, const HandAxes& R, const Neighbourhood& slab, const float* nx,
                        const float* ny, const float* nz, const HandPlane& plane, const HandScratch& scratch);

/// Brute-force reference: every cloud point against every box of gripper.h's HandVolumes (and
/// the support plane), at every placement and depth step. s = sample [m]; normals from the cloud.
HandResult EvaluateHandReference(const HandSearchParams& p, const HandAxes& R, const Vec3f& s,
                                 const CloudView& cloud, const HandPlane& plane);

/// The best collision level this CPU runs (AVX-512F: kAvx512, AVX2: kAvx2), capped by
/// CapCollisionIsaForTest.
CollisionIsa CpuCollisionIsa();

/// Tests and benchmarks only: MakeHandSearchParams chooses at most `max` (kAvx512: the CPU's
/// best again).
void CapCollisionIsaForTest(CollisionIsa max);
/// Tests only: CapCollisionIsaForTest(portable ? kPortable : kAvx512).
void ForcePortableCollisionForTest(bool portable);

/// The support plane seen from one hand frame (inactive when !check_plane or !valid).
struct SupportPlane;
HandPlane MakeHandPlane(const HandSearchParams& p, const SupportPlane& plane, const HandAxes& R, const Vec3f& s);

}  // namespace tongs
