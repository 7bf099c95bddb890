// Training datasets of grasp images: a compact, sharded, resumable on-disk format
// (documented in docs/training.md, read from Python by python/tongs_train/dataset.py).
//
// A dataset is a directory:
//   manifest.json                 whole-dataset summary (shard list, counts, config, seed, commit);
//                                 rebuilt from the shard markers by WriteManifest
//   shard_KKKKK.images            N x 54,000 bytes: uint8 CHW 15x60x60 per example
//                                 (kernels/image_batch.h layout WITHOUT its 64-byte stride padding)
//   shard_KKKKK.labels            N bytes: 1 = positive (collision-free, full antipodal), 0 = negative
//   shard_KKKKK.meta              N x 96 bytes: ExampleMeta records, little-endian
//   shard_KKKKK.json              the completion marker: written last (write to .tmp, rename), so
//                                 a shard without it is incomplete and is regenerated on a rerun
// Counts follow from file sizes (images = 54,000 N bytes, meta = 96 N). A shard is a fixed range of
// scenes; which shards a process generates is `--shard K/N` (shard index % N == K).
//
// Errors: IO failures throw tongs::Error(kIo) naming the file; inconsistent shards (sizes that do not
// agree) throw kInvalidInput naming the shard.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace tongs {

inline constexpr int kDatasetVersion = 1;
inline constexpr std::size_t kDatasetImageBytes = 15 * 60 * 60;  ///< 54,000 per example

/// ExampleMeta::flags bits.
namespace example {
enum Flags : uint8_t {
  kHalfAntipodal = 1u << 0,  ///< one finger has a viable contact (GPD SPEC (f) "half")
  kFullAntipodal = 1u << 1,  ///< both fingers (SPEC (f) "full"); the label also needs !kCollides
  kCollides = 1u << 2,       ///< the hand hits a full object mesh or the table
  kTwin = 1u << 3,           ///< image of the hand's symmetric twin R diag(1,-1,-1) of the previous example
  kProjected = 1u << 4,      ///< approach projected onto the support plane (HCR'18 §3.2.3)
};
}  // namespace example

/// Candidate generation mode an example came from (the planner's modes).
enum class ExampleMode : uint8_t { kGpd = 0, kImproved = 1 };

/// Per-example metadata: 96 bytes, little-endian, no padding (numpy dtype in dataset.py).
struct ExampleMeta {
  uint32_t scene_id = 0;     ///< global scene index in the dataset
  int32_t object_id = -1;    ///< grasped object's id (mesh index in the set, or a unique procedural
                             ///< instance id), -1 when the closing region holds no object point
  uint8_t mode = 0;          ///< ExampleMode
  uint8_t label = 0;         ///< same as the .labels byte
  uint8_t flags = 0;         ///< example::Flags
  uint8_t scene_kind = 0;    ///< 0 isolated, 1 clutter (pile)
  float sample[3] = {0, 0, 0};    ///< hand-frame origin, base frame [m]
  float rotation[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  ///< columns approach, binormal, axis (column-major)
  float bottom_m = 0, top_m = 0, center_m = 0;      ///< closing box in the hand frame [m]
  float width_m = 0;         ///< grasp width [m]
  uint32_t closing_points = 0;  ///< full-surface points in the closing region (label geometry)
  uint32_t reserved = 0;        ///< 0
  float depth_m = 0;         ///< approach depth (CandidateBatch::depth_m) [m]
  uint32_t candidate_index = 0;  ///< index of the candidate in its scene's batch for this mode
  float score = 0;           ///< free slot (e.g. a model's score when re-scored); 0 from datagen
};
static_assert(sizeof(ExampleMeta) == 96, "ExampleMeta is a 96-byte on-disk record");

/// File names of shard k inside `dir`.
std::string ShardPath(const std::string& dir, int shard, const char* suffix);

/// Appends examples to one shard and marks it complete. Files are written to their final names as
/// they grow; the marker (shard_KKKKK.json) is written only by Finish(), atomically.
class ShardWriter {
 public:
  /// Creates (truncates) the shard's data files. `config_hash` identifies the generating config:
  /// a rerun keeps a shard only if its marker carries the same hash (ShardComplete).
  ShardWriter(std::string dir, int shard, uint64_t config_hash);
  ~ShardWriter();
  ShardWriter(const ShardWriter&) = delete;
  ShardWriter& operator=(const ShardWriter&) = delete;

  /// `image_chw` points to 54,000 bytes (one ImageBatch image without padding).
  void Add(const uint8_t* image_chw, const ExampleMeta& meta);
  /// Flushes, closes and writes the marker with these extra JSON members (already formatted, e.g.
  /// "\"scenes\": [0, 10]"; may be empty).
  void Finish(const std::string& extra_json_members = {});

  std::size_t count() const noexcept { return count_; }
  std::size_t positives() const noexcept { return positives_; }

 private:
  std::string dir_;
  int shard_;
  uint64_t config_hash_;
  std::FILE* images_ = nullptr;
  std::FILE* labels_ = nullptr;
  std::FILE* meta_ = nullptr;
  std::size_t count_ = 0, positives_ = 0;
};

/// True if shard k has a completion marker whose config hash equals `config_hash` and whose data
/// files have the sizes the marker states.
bool ShardComplete(const std::string& dir, int shard, uint64_t config_hash);

/// One shard read back into memory (tests, tools; Python memory-maps the same files).
struct ShardData {
  std::size_t count = 0;
  std::vector<uint8_t> images;     ///< count x 54,000
  std::vector<uint8_t> labels;     ///< count
  std::vector<ExampleMeta> meta;   ///< count
};
/// Reads shard k; throws tongs::Error (kIo for a missing file, kInvalidInput when the sizes of the
/// three files disagree or the marker is missing).
ShardData ReadShard(const std::string& dir, int shard);

/// Summary of a dataset directory for the manifest.
struct DatasetSummary {
  int num_shards = 0;                ///< shards planned
  std::vector<int> complete_shards;  ///< shards with a marker (any hash), ascending
  std::size_t count = 0, positives = 0;
};
/// Scans the markers of shards [0, num_shards) (sizes from the data files).
DatasetSummary SummariseDataset(const std::string& dir, int num_shards);

/// Writes dir/manifest.json (atomic rename) from the shard markers: version, image shape, shard
/// list with counts, totals, and `header_json_members` (already formatted JSON members: config,
/// seed, mesh set, git commit ...). Returns the summary it wrote.
DatasetSummary WriteManifest(const std::string& dir, int num_shards, const std::string& header_json_members);

/// JSON string literal of s (quotes and escapes), for the hand-formatted members above.
std::string JsonQuote(const std::string& s);

/// FNV-1a 64 of a byte string (config fingerprints).
uint64_t Fnv1a64(const std::string& bytes);

}  // namespace tongs
