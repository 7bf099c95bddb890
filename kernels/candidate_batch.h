// CandidateBatch: grasp candidates in structure-of-arrays form (STYLE.md §4).
//
// Hand frame as in GPD (../shared/reference/gpd/SPEC.md (a)): rotation R with columns
// approach, binormal (closing direction), axis (finger height direction), in the base frame.
// A point p in the hand frame of candidate i is R_i^T (p - sample_i). The closing box spans
// approach coordinate (bottom, top), binormal (center - width/2, center + width/2) around the
// sample; the palm centre (GPD's "position") is sample + R (bottom, center, 0).
//
// Capacity comes from config and is allocated once (Reserve); size changes freely below it.
// Lanes in [size, PadToBlock(size)) have flags == 0 and are never read as data.
#pragma once

#include <cstddef>
#include <cstdint>

#include "geometry/aligned.h"
#include "geometry/types.h"

namespace tongs {

namespace cand {
enum Flags : uint8_t {
  kValid = 1u << 0,       ///< feasible candidate (collision-free, non-empty closing region)
  kCollides = 1u << 1,    ///< rejected by the collision test
  kProjected = 1u << 2,   ///< approach projected onto the support plane (HCR'18 §3.2.3)
  kAntipodal = 1u << 3,   ///< GPD's full antipodal label (training only)
  kHalfAntipodal = 1u << 4,
  kNeighbour = 1u << 5,   ///< added by neighbour-based selection (HCR'18 §3.3)
  kClusterMean = 1u << 6, ///< a cluster's mean pose (HCR'18 §3.3)
};
}  // namespace cand

struct CandidateBatch {
  static constexpr std::size_t kBlock = kSimdPad;

  AlignedVec<float> sx, sy, sz;   ///< sample point (hand-frame origin), base frame [m]
  AlignedVec<float> px, py, pz;   ///< palm centre = sample + R (bottom, center, 0), base frame [m]
  AlignedVec<float> approach[3];  ///< R column 0, base frame (unit)
  AlignedVec<float> binormal[3];  ///< R column 1: closing direction (unit)
  AlignedVec<float> axis[3];      ///< R column 2: finger height direction (unit)
  AlignedVec<float> bottom_m;     ///< approach coordinate of the palm, hand frame [m]
  AlignedVec<float> top_m;        ///< approach coordinate of the fingertips, hand frame [m]
  AlignedVec<float> center_m;     ///< binormal coordinate of the closing region's centre [m]
  AlignedVec<float> width_m;      ///< grasp width: extent of the closed-on points along binormal [m]
  AlignedVec<float> depth_m;      ///< approach depth: top - init_bite, how far the hand advanced [m]
  AlignedVec<float> score;        ///< CNN score S_cnn (logit difference)
  AlignedVec<uint32_t> sample_index;  ///< index of the source sample (into the sample list)
  AlignedVec<uint32_t> cell_index;    ///< grid cell: (y_rot * n_z_rot + z_rot) * n_fingers + finger
  AlignedVec<uint8_t> flags;          ///< cand::Flags; tail lanes 0

  std::size_t size = 0;

  /// Allocates every column for `capacity` candidates (padded). Call once, at set-up.
  void Reserve(std::size_t capacity);
  std::size_t capacity() const noexcept { return flags.size(); }
  /// Sets size (<= capacity) and clears flags of the padded tail.
  void Resize(std::size_t n);

  Mat3 rotation(std::size_t i) const {
    Mat3 R;
    for (int r = 0; r < 3; ++r) {
      R(r, 0) = approach[r][i];
      R(r, 1) = binormal[r][i];
      R(r, 2) = axis[r][i];
    }
    return R;
  }
  void set_rotation(std::size_t i, const Mat3& R) {
    for (int r = 0; r < 3; ++r) {
      approach[r][i] = static_cast<float>(R(r, 0));
      binormal[r][i] = static_cast<float>(R(r, 1));
      axis[r][i] = static_cast<float>(R(r, 2));
    }
  }
  Vec3 sample(std::size_t i) const { return {sx[i], sy[i], sz[i]}; }
  Vec3 palm(std::size_t i) const { return {px[i], py[i], pz[i]}; }
  bool valid(std::size_t i) const { return flags[i] & cand::kValid; }

  /// Copies candidate j of `src` into slot i of this batch.
  void CopyFrom(std::size_t i, const CandidateBatch& src, std::size_t j);
};

}  // namespace tongs
