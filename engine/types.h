// Public result types of the Planner. Frames and units in every name (STYLE.md §9).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "geometry/types.h"

namespace tongs {

/// One ranked grasp. The hand frame is GPD's: columns of T_base_grasp.linear() are approach,
/// binormal (closing direction) and hand axis; the origin is the palm centre (GPD's "position"),
/// so the fingertips sit at origin + (top - bottom) * approach.
struct Grasp {
  Isometry3 T_base_grasp = Isometry3::Identity();  ///< palm-centred hand frame in the base frame
  Vec3 sample_base = Vec3::Zero();  ///< the sample point the candidate grew from, base frame [m]
  double width_m = 0;               ///< grasp width: extent of the points between the fingers [m]
  double depth_m = 0;               ///< approach depth beyond the initial bite [m]
  double finger_length_m = 0;       ///< top - bottom: palm-to-fingertip distance [m]
  float score_cnn = 0;              ///< S_cnn, the network's logit difference
  float score_cluster = 0;          ///< S_k, the mean S_cnn of its cluster (HCR'18 §3.3); = S_cnn for GPD
  float score = 0;                  ///< S = α·S_cnn + (1−α)·S_k (HCR'18 Eq. 1); ranking key
  uint8_t flags = 0;                ///< cand::Flags of the source candidate
  int32_t cluster = -1;             ///< cluster id in selection, -1 if none
  uint32_t candidate = 0;           ///< index in the candidate batch (or extra batch, see flags)
};

}  // namespace tongs
