// Candidate generation (HCR'18 §3.2): sample -> local frame -> grid search -> collision and
// approach depth -> projection -> CandidateBatch. GenerateCandidates chains the kernels.
//
// Modes. "gpd" reproduces GPD/GPG (SPEC (a), (b), (f)) with its intended behaviour (seeded
// sampling, no padded crop); "improved" enables every HCR'18 change. Each change is one field, so
// ablations switch them one at a time:
//   sampler.mode           uniform | attentional          §3.2.1
//   grid.num_y_rotations   1 (2D)  | 5 (3D)               §3.2.2
//   projection.enabled     false   | true                 §3.2.3
//   collision.depth_mode   deepen  | conservative         §3.2.4
//   collision.check_support_plane, collision.cover_hand_volume: false | true (hand boxes clear the
//                          table; query ball covers the whole hand — GPD's 0.11 m ball does not)
//
// Parallelism and determinism: samples are processed in fixed chunks by the Executor; each
// (sample, cell) writes its own slot of a slot batch (samples x cells); an ordered compaction
// copies the kept slots into the output. The output is bit-identical for every backend and thread
// count. Steady state: no heap allocation (CandidateWorkspace::Reserve sizes everything; a cloud
// larger than reserved grows the buffers once).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/exec.h"
#include "geometry/gripper.h"
#include "kernels/antipodal.h"
#include "kernels/candidate_batch.h"
#include "kernels/collision.h"
#include "kernels/frames.h"
#include "kernels/grid_search.h"
#include "kernels/projection.h"
#include "kernels/sampler.h"

namespace tongs {

enum class CandidateMode { kGpd, kImproved };
inline constexpr EnumEntry<CandidateMode> kCandidateModeNames[] = {
    {"gpd", CandidateMode::kGpd},
    {"improved", CandidateMode::kImproved},
};

struct CandidateConfig {
  GripperConfig gripper;
  SamplerConfig sampler;
  FrameConfig frames;
  GridSearchConfig grid;
  CollisionConfig collision;
  ProjectionConfig projection;
  AntipodalConfig antipodal;
  bool compute_antipodal = true;  ///< label every valid candidate (GPD always does) []
  int grain = 8;                  ///< samples per parallel chunk (fixed: determinism) []

  /// Slots (and output capacity): num_samples x orientations per sample.
  std::size_t max_candidates() const {
    return static_cast<std::size_t>(sampler.num_samples) * static_cast<std::size_t>(grid.num_cells());
  }

  template <class V>
  void VisitFields(V& v) {
    v("gripper", gripper);
    v("sampler", sampler);
    v("frames", frames);
    v("grid", grid);
    v("collision", collision);
    v("projection", projection);
    v("antipodal", antipodal);
    v("compute_antipodal", compute_antipodal);
    v("grain", grain);
  }
  void Validate(std::string_view prefix) const;
};

/// The presets: kGpd = GPD's eigen_params.cfg behaviour; kImproved = every HCR'18 change, with
/// the given gripper model (the paper uses the Robotiq 3-finger in pinch mode; the default keeps
/// GPD's hand so that the modes differ only by the algorithm).
CandidateConfig CandidateConfigFor(CandidateMode mode, GripperModel gripper = GripperModel::kGpdParallel);

/// Per-stage counts of the last call (for traces and benchmarks).
struct CandidateStats {
  std::size_t samples = 0;      ///< samples drawn
  std::size_t frames = 0;       ///< samples with a local frame
  std::size_t evaluated = 0;    ///< orientations evaluated
  std::size_t valid = 0;        ///< valid candidates
  std::size_t projected = 0;    ///< candidates whose approach was projected (§3.2.3)
  std::size_t neighbours = 0;   ///< sum of hand-neighbourhood sizes (work measure)
};

/// Buffers of one CandidateGenerator: neighbourhood index, per-thread scratch, slot batch.
class CandidateWorkspace {
 public:
  CandidateWorkspace();
  ~CandidateWorkspace();
  CandidateWorkspace(CandidateWorkspace&&) noexcept;
  CandidateWorkspace& operator=(CandidateWorkspace&&) noexcept;

  /// Sizes everything for `config`, clouds up to `max_points` and `threads` concurrent workers.
  void Reserve(const CandidateConfig& config, std::size_t max_points, int threads);

  /// The sample indices (into the cloud) drawn by the last GenerateCandidates call;
  /// CandidateBatch::sample_index indexes this list.
  std::span<const uint32_t> samples() const;

  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// Full chain: SampleIndices, then GenerateCandidatesAt. `out` must have capacity >=
/// config.max_candidates() (Reserve it once). Throws tongs::Error (kInvalidInput) on an invalid
/// config, a cloud without normals or non-finite plane; nothing else.
void GenerateCandidates(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                        uint64_t seed, const Executor& exec, CandidateWorkspace& ws, CandidateBatch& out,
                        CandidateStats* stats = nullptr);

/// From given sample indices (into `cloud`), e.g. GPD's dumped samples. At most
/// config.sampler.num_samples of them are used; `out` must hold their orientations (capacity >=
/// min(samples, num_samples) x grid cells). reuse_index: the previous call of this workspace
/// had the same cloud and config, so its neighbour index (built per call otherwise: on a large
/// cloud the larger part of a call over few samples) still holds; e.g. one frame's samples in
/// chunks under a deadline.
void GenerateCandidatesAt(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                          std::span<const uint32_t> samples, const Executor& exec, CandidateWorkspace& ws,
                          CandidateBatch& out, CandidateStats* stats = nullptr, bool reuse_index = false);

/// Plain serial reference of GenerateCandidatesAt: brute-force neighbourhoods and
/// EvaluateHandReference for every orientation. Same output, slowly (tests only).
void GenerateCandidatesReference(const CandidateConfig& config, const CloudView& cloud, const SupportPlane& plane,
                                 std::span<const uint32_t> samples, CandidateBatch& out);

}  // namespace tongs
