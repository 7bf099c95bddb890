// Final grasp selection: GPD's top-N / clustering baseline and the neighbour-based strategy of
// HCR'18 §3.3.
//
// Neighbour-based selection (HCR'18 §3.3), step by step:
//   1. take the top N_s candidates by S_cnn (ties: lower index first);
//   2. cluster them greedily in rank order: a candidate joins the first cluster whose seed is
//      within cluster_distance_m (palm position) and cluster_angle_deg (rotation geodesic, with the
//      parallel hand's 180° symmetry about the approach axis); otherwise it seeds a new cluster;
//   3. every cluster smaller than n_c is topped up with candidates generated around its seed
//      (small shifts along the binormal and hand axis, small rotations about the hand axis and the
//      binormal); the caller collision-checks, encodes and scores them (NeighbourScorer);
//   4. every cluster gets its mean pose as one more candidate, also scored;
//   5. S_k = mean S_cnn over the cluster's valid members (originals, top-ups, mean pose);
//      S(g) = α S_cnn(g) + (1 − α) S_k(g) (Eq. 1, α = 0.7); originals are kept beside the
//      mean poses, and the whole set is ranked by S (ties: lower candidate index first).
// GPD baseline (SPEC (e)): top num_selected by score; clustering only if min_inliers > 0.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "engine/types.h"
#include "geometry/config_fields.h"
#include "kernels/candidate_batch.h"

namespace tongs {

enum class SelectionStrategy { kGpd, kNeighbour };
inline constexpr EnumEntry<SelectionStrategy> kSelectionStrategyNames[] = {
    {"gpd", SelectionStrategy::kGpd}, {"neighbour", SelectionStrategy::kNeighbour}};

struct SelectionConfig {
  SelectionStrategy strategy = SelectionStrategy::kNeighbour;
  int num_output = 10;        ///< grasps returned, best first (GPD's num_selected is 5)
  // GPD clustering (SPEC (e)); off in GPD's shipped config (min_inliers = 0).
  int gpd_min_inliers = 0;               ///< 0 disables GPD clustering
  double gpd_axis_angle_deg = 12.0;      ///< inlier: hand axes within this angle (|cos|)
  double gpd_distance_m = 0.05;          ///< inlier: palm positions within this distance [m]
  double gpd_axis_distance_m = 0.005;    ///< inlier: offset orthogonal to the axis [m]
  // Neighbour-based (HCR'18 §3.3); the paper gives α only, the rest are ours (see README).
  int top_n = 20;                        ///< N_s: candidates clustered
  int min_cluster_size = 4;              ///< n_c: smaller clusters are topped up
  double cluster_distance_m = 0.02;      ///< palm positions within this distance [m] (≈ half a finger gap)
  double cluster_angle_deg = 20.0;       ///< rotations within this geodesic angle [deg]
  double neighbour_shift_m = 0.005;      ///< top-up shift along binormal / axis [m]
  double neighbour_angle_deg = 7.5;      ///< top-up rotation about axis / binormal [deg]
  double alpha = 0.7;                    ///< α of Eq. 1 (paper: 0.7 in all experiments)

  template <class V>
  void VisitFields(V& v) {
    v.Enum("strategy", strategy, kSelectionStrategyNames);
    v("num_output", num_output);
    v("gpd_min_inliers", gpd_min_inliers);
    v("gpd_axis_angle_deg", gpd_axis_angle_deg);
    v("gpd_distance_m", gpd_distance_m);
    v("gpd_axis_distance_m", gpd_axis_distance_m);
    v("top_n", top_n);
    v("min_cluster_size", min_cluster_size);
    v("cluster_distance_m", cluster_distance_m);
    v("cluster_angle_deg", cluster_angle_deg);
    v("neighbour_shift_m", neighbour_shift_m);
    v("neighbour_angle_deg", neighbour_angle_deg);
    v("alpha", alpha);
  }
  void Validate(std::string_view prefix) const;

  /// Upper bound on extra candidates step 3 + 4 can create (sizes the extra batch).
  std::size_t MaxExtraCandidates() const {
    return static_cast<std::size_t>(top_n) * static_cast<std::size_t>(min_cluster_size + 1);
  }
};

/// Called once with all generated candidates (top-ups and mean poses): must set their flags
/// (cand::kValid when collision-free and non-empty) and S_cnn in `score`. Virtual: once per plan.
class NeighbourScorer {
 public:
  virtual ~NeighbourScorer() = default;
  virtual void CheckAndScore(CandidateBatch& extra) = 0;
};

/// Scratch for selection, sized once from config (no allocation per call afterwards).
struct SelectionWorkspace {
  void Reserve(const SelectionConfig& cfg, std::size_t max_candidates);
  std::vector<uint32_t> order;         ///< candidate indices ranked by S_cnn
  std::vector<int32_t> cluster_of;     ///< per top-N entry
  std::vector<uint32_t> seeds;         ///< top-N rank of each cluster's seed
  std::vector<uint32_t> cluster_size;
  std::vector<double> cluster_sum;
  std::vector<uint32_t> cluster_count;
  std::vector<int32_t> extra_cluster;  ///< cluster of each extra candidate
  CandidateBatch extra;                ///< generated candidates (top-ups + mean poses)
  std::vector<Grasp> pool;             ///< everything ranked in the final step
};

/// Rotation distance with the parallel hand's symmetry (a 180° turn about the approach axis swaps
/// the fingers and gives the same grasp) [rad].
double SymmetricRotationAngle(const Mat3& a, const Mat3& b);

/// Fills `out` (cleared first, capacity kept) with the ranked grasps, best first.
/// `cands` holds scored candidates (flags & kValid, score = S_cnn).
void SelectGrasps(const CandidateBatch& cands, const SelectionConfig& cfg, NeighbourScorer* scorer,
                  SelectionWorkspace& ws, std::vector<Grasp>& out);

/// Converts candidate i of a batch into a Grasp (S = S_k = S_cnn).
Grasp ToGrasp(const CandidateBatch& b, std::size_t i);

}  // namespace tongs
