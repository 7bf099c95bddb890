// Image encoder: GPD's 15-channel 60x60 grasp images (HCR'18 §3.2, GPD SPEC (c)), written
// straight into a preallocated ImageBatch (uint8 CHW, ImageBatch::kStride per image).
//
// Per candidate i (hand frame R_i = [approach, binormal, axis], origin = sample s_i):
//   neighbours of the candidate's sample (CSR by sample_index, nearest first: GPD's 0.10 m
//   radius list; the order matters for the normals channel) go to the hand frame R^T (p - s),
//   points strictly inside the image box are binned in three views, and each view gives
//   |normal| x3, depth and shadow channels (view v -> channels 5v .. 5v+4).
// Channel arithmetic follows GPD bit for bit (float32 cell state, FMAs where GPD's -mfma build
// contracts, OpenCV's dilation / NORM_MINMAX / convertTo rounding), so the 12 normal and depth
// channels reproduce GPD's images byte for byte (tests/kernels/encoder_conformance_test.cc).
//
// Shadow channels (GPD SPEC (c) step 4). GPD draws 33 uniform points on a 0.10 m segment behind
// every neighbour (direction: camera -> neighbourhood mean), voxelises them at 3 mm into a hash
// set, and turns each voxel back into a point with a N(0, 0.9 mm) jitter from random_device.
// tongs runs the same random process with the counter-based RNG (geometry/random.h): the draws
// of neighbour k of sample j are keyed (seed, j, k), the jitter of voxel v by (seed, j, key(v)),
// so every hand of a sample sees the same shadow, as in GPD. The fast path never builds the
// full shadow: a voxel can only reach the image box if its corner lies within the jitter
// bound of the box, so only draws landing in the (expanded) box are voxelised, deduplicated in
// a dense bitmap, and visited in lexicographic voxel order. The reference builds the whole
// shadow in a sorted set; both give byte-identical images (tests hold them so). Relative to
// GPD the shadow is the same random process (same r quantisation, voxel rule, jitter law);
// only the random numbers differ, see bench/RESULTS_kernels_encoder.md for the measured
// agreement with GPD's dumped shadow channels.
//
// Kernels never throw or print; EncodeImages validates its inputs once (TONGS_CHECK).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "geometry/aligned.h"
#include "geometry/cloud.h"
#include "geometry/config_fields.h"
#include "geometry/exec.h"
#include "geometry/types.h"
#include "kernels/candidate_batch.h"
#include "kernels/image_batch.h"

namespace tongs {

/// The image box in the hand frame (GPD SPEC (c), cfg/image_geometry_15channels.cfg). All
/// bounds are strict: approach in (bottom, bottom + depth), binormal in (center - outer/2,
/// center + outer/2), axis in (-half_height, +half_height).
struct ImageGeometry {
  double depth_m = 0.06;           ///< box extent along approach from the palm [m] (GPD volume_depth)
  double outer_diameter_m = 0.10;  ///< box extent along binormal, centred on center [m] (GPD volume_width)
  double half_height_m = 0.02;     ///< half extent along the hand axis [m] (GPD volume_height, a half-extent)

  template <class V>
  void VisitFields(V& v) {
    v("depth_m", depth_m);
    v("outer_diameter_m", outer_diameter_m);
    v("half_height_m", half_height_m);
  }
  void Validate(std::string_view prefix) const;
};

enum class ShadowMode {
  kGenerate,  ///< deterministic shadow from the neighbours (counter-based RNG)
  kGiven,     ///< shadow points supplied by the caller (EncoderInputs::shadow_points), e.g. GPD's dump
  kNone,      ///< shadow channels left zero
};
inline constexpr EnumEntry<ShadowMode> kShadowModeNames[] = {
    {"generate", ShadowMode::kGenerate}, {"given", ShadowMode::kGiven}, {"none", ShadowMode::kNone}};

/// GPD's occlusion fill (SPEC (c) step 4, hand_set.cpp calculateShadow).
struct ShadowConfig {
  ShadowMode mode = ShadowMode::kGenerate;  ///< where the shadow points come from
  double length_m = 0.10;          ///< segment length L behind each point [m] (GPD: max(depth, height, width))
  double voxel_m = 0.003;          ///< voxel size of the dedup grid [m] (GPD: 0.003)
  int steps = 33;                  ///< draws per neighbour (GPD: floor(L / voxel) = 33)
  double jitter_sigma_m = 0.0009;  ///< std-dev of the per-voxel jitter along (1,1,1) [m] (GPD: 0.3 voxel)
  double jitter_clamp = 6.0;       ///< |N(0,1)| draws are clamped here [sigma]: bounds the reach of a voxel (P(|g|>6) = 2e-9)
  uint64_t seed = 0x7A6B5C4D3E2F1001ull;  ///< RNG seed (tongs: deterministic; GPD: random_device)

  template <class V>
  void VisitFields(V& v) {
    v.Enum("mode", mode, kShadowModeNames);
    v("length_m", length_m);
    v("voxel_m", voxel_m);
    v("steps", steps);
    v("jitter_sigma_m", jitter_sigma_m);
    v("jitter_clamp", jitter_clamp);
    v("seed", seed);
  }
  void Validate(std::string_view prefix) const;
};

struct ImageEncoderConfig {
  ImageGeometry geometry;  ///< image box
  ShadowConfig shadow;     ///< shadow channels
  int max_neighbours = 8192;  ///< capacity of one sample's neighbour list (workspace sizing) [points]

  template <class V>
  void VisitFields(V& v) {
    v("geometry", geometry);
    v("shadow", shadow);
    v("max_neighbours", max_neighbours);
  }
  void Validate(std::string_view prefix) const;
};

/// A hand pose in double precision (GPD keeps poses in double). The CandidateBatch entry point
/// widens its float columns to this; conformance tests pass GPD's double poses directly.
struct HandPose {
  Mat3 R = Mat3::Identity();  ///< columns approach, binormal, axis (base frame)
  Vec3 sample = Vec3::Zero();  ///< hand-frame origin, base frame [m]
  double bottom_m = 0.0;       ///< approach coordinate of the palm [m]
  double center_m = 0.0;       ///< binormal coordinate of the closing region's centre [m]
  uint32_t sample_index = 0;   ///< row of the neighbour / shadow lists
  bool valid = true;           ///< invalid poses get an all-zero image
};

/// Per-sample lists in CSR form: entries of sample j are [offsets[j], offsets[j+1]).
struct NeighbourLists {
  std::span<const uint32_t> offsets;  ///< size n_samples + 1, non-decreasing
  std::span<const uint32_t> indices;  ///< cloud indices, nearest first (GPD's radius-search order)
};
/// Caller-supplied shadow points per sample (ShadowMode::kGiven), xyz interleaved, base frame.
struct ShadowPointLists {
  std::span<const uint32_t> offsets;  ///< size n_samples + 1
  std::span<const double> xyz;        ///< 3 * offsets.back() values [m], in the order to accumulate
};

struct EncoderInputs {
  CloudView cloud;                 ///< points and normals (normals required)
  NeighbourLists neighbours;       ///< by sample index
  Vec3 viewpoint = Vec3::Zero();   ///< camera origin for the shadow direction, base frame [m]
  ShadowPointLists shadow_points;  ///< used only with ShadowMode::kGiven
};

/// Scratch for EncodeImages, sized once from config; reused across calls without allocation.
/// Holds `slots` independent per-task scratch sets (one per concurrently running task).
class EncoderWorkspace {
 public:
  EncoderWorkspace() = default;
  /// Sizes scratch for `slots` concurrent tasks (use the executor's thread count; <= 64).
  EncoderWorkspace(const ImageEncoderConfig& config, int slots) { Reserve(config, slots); }
  ~EncoderWorkspace();
  EncoderWorkspace(EncoderWorkspace&&) noexcept;
  EncoderWorkspace& operator=(EncoderWorkspace&&) noexcept;

  void Reserve(const ImageEncoderConfig& config, int slots);
  /// Capacity of the per-sample grouping (grows on demand at the API boundary, then reused).
  void ReserveCandidates(std::size_t candidates, std::size_t samples);
  int slots() const noexcept { return slots_; }

  struct Impl;
  Impl* impl() const noexcept { return impl_; }

 private:
  Impl* impl_ = nullptr;
  int slots_ = 0;
};

/// Encodes candidate i of `batch` into out.image(i) for i < batch.size (index-keyed slots;
/// candidates without cand::kValid get an all-zero image). Sets out.size = batch.size.
/// out must have capacity >= batch.size; `ws` must have been reserved with this config and at
/// least executor.threads() slots. Output is bit-identical for every backend and thread count.
void EncodeImages(const EncoderInputs& in, const CandidateBatch& batch,
                  const ImageEncoderConfig& config, EncoderWorkspace& ws, const Executor& exec,
                  ImageBatch& out);

/// Same, from double-precision poses (pose i -> out.image(i)).
void EncodeImages(const EncoderInputs& in, std::span<const HandPose> poses,
                  const ImageEncoderConfig& config, EncoderWorkspace& ws, const Executor& exec,
                  ImageBatch& out);

/// Plain serial reference: GPD's algorithm step by step, building the whole shadow in a sorted
/// set. Allocates freely; for tests. Byte-identical to EncodeImages.
void EncodeImagesReference(const EncoderInputs& in, std::span<const HandPose> poses,
                           const ImageEncoderConfig& config, ImageBatch& out);

/// Widens candidate i of a batch to a double pose (sample_index, valid flag included).
HandPose HandPoseFromBatch(const CandidateBatch& batch, std::size_t i);

}  // namespace tongs
