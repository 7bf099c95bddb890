// GPD's 15-channel LeNet (GPD SPEC (d)): weights, loading, and the batched forward pass.
//
//   conv1 15x60x60 -> 20x56x56 (5x5, no pad, bias, NO activation)
//   pool1 max 2x2/2 -> 20x28x28
//   conv2 -> 50x24x24 (5x5, bias, no activation)      pool2 -> 50x12x12
//   flatten in GPD's HWC order: feature (r*12+q)*50 + c
//   ip1 7200 -> 500 + bias + ReLU      ip2 500 -> 2 + bias      score = logit1 - logit0
//
// Input: uint8 CHW images (kernels/image_batch.h), values 0..255 used WITHOUT scaling, as GPD's
// Eigen path does (SPEC (d), NOTE 8).
//
// Four implementations share these weights:
//   * ForwardReference: plain scalar loops, the reference every other path is held to.
//   * ForwardBatch(kFp32): Highway SIMD, dynamic dispatch per batch chunk (AVX3/AVX2/SSE4/SSSE3/
//     SCALAR), direct convolution register-blocked over (5 output channels x N pixel vectors),
//     weights packed once in the LeNet constructor. Every pixel/unit sums its products in the same
//     order as the reference (bias first, then input channel, kernel row, kernel column), so on
//     FMA targets (AVX2, AVX3) the SIMD result equals the reference bit for bit.
//   * ForwardBatch(kInt8 / kInt8Full): conv1 and conv2 (and ip1 for kInt8Full) in int8 (AVX-512
//     VNNI when the CPU has it, else AVX2, else a portable integer loop; all three give the
//     identical int32 sums, see Int8Path). See nn/README.md for the measured accuracy cost. fp32 is
//     the default.
//   * ForwardBatch(kFp32Winograd): conv1 and conv2 in fp32 through Winograd F(4x4, 5x5) (6.25x
//     fewer multiplies in the convolutions' GEMMs, score within ~1e-5 of the reference; nn/README.md),
//     the rest as kFp32.
//
// Determinism: the score of image i depends only on image i (not on batch size, batch
// composition, chunking or thread count) for a given path and SIMD target.
//
// Errors: the loaders throw tongs::Error (kIo / kInvalidInput) naming the file and the problem.
// The forward functions never throw or print.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/aligned.h"
#include "geometry/config_fields.h"
#include "geometry/exec.h"
#include "kernels/image_batch.h"

namespace tongs {

/// LeNet-15 shapes (GPD SPEC (d)).
struct LeNetShape {
  static constexpr int kInChannels = 15, kInSize = 60;
  static constexpr int kC1 = 20, kC1Size = 56, kP1Size = 28;
  static constexpr int kC2 = 50, kC2Size = 24, kP2Size = 12;
  static constexpr int kK = 5;                      ///< kernel side of both convolutions
  static constexpr int kFlat = kC2 * kP2Size * kP2Size;  ///< 7,200
  static constexpr int kHidden = 500, kOut = 2;
  /// Multiply-adds per image: conv1 23.52 M + conv2 14.4 M + ip1 3.6 M + ip2 1 k = 41.5 M.
  static constexpr double kMacsConv1 = 20.0 * 15 * 25 * 56 * 56;
  static constexpr double kMacsConv2 = 50.0 * 20 * 25 * 24 * 24;
  static constexpr double kMacsIp1 = 7200.0 * 500, kMacsIp2 = 500.0 * 2;
};

/// The eight parameter tensors, float32, in GPD's file layouts (SPEC (d)).
struct LeNetWeights {
  std::vector<float> conv1_w;  ///< [20][15][5][5] row-major
  std::vector<float> conv1_b;  ///< [20]
  std::vector<float> conv2_w;  ///< [50][20][5][5] row-major
  std::vector<float> conv2_b;  ///< [50]
  std::vector<float> ip1_w;    ///< column-major 500x7200: weight(unit u, feature k) at k*500 + u
  std::vector<float> ip1_b;    ///< [500]
  std::vector<float> ip2_w;    ///< column-major 2x500: weight(u, k) at k*2 + u
  std::vector<float> ip2_b;    ///< [2]

  /// Throws tongs::Error(kInvalidInput) naming the tensor whose size is wrong or which holds a
  /// non-finite value.
  void Validate() const;
};

/// Reads GPD's params directory (models/lenet/15channels/params/): eight headerless little-endian
/// float32 files conv1_weights.bin ... ip2_biases.bin. Throws tongs::Error(kIo) for a missing or
/// unreadable file, kInvalidInput for a wrong size (message names the file, expected and actual
/// bytes) or non-finite values.
LeNetWeights LoadGpdParams(const std::string& dir);

/// The project's own weight file (format in nn/README.md): magic "TONGSNN\0", version, tensor
/// table (name, shape), float32 data, FNV-1a 64 checksum. Throws tongs::Error naming the file and
/// the problem (bad magic, unsupported version, tensor name/shape mismatch, truncation, trailing
/// bytes, checksum mismatch, non-finite values).
LeNetWeights LoadWeightFile(const std::string& path);
void SaveWeightFile(const LeNetWeights& weights, const std::string& path);
/// In-memory forms of the same format; `name` labels error messages.
std::vector<uint8_t> SerializeWeights(const LeNetWeights& weights);
LeNetWeights ParseWeights(std::span<const uint8_t> bytes, std::string_view name);

/// kFp32: the reference precision (the nn/ API default). kInt8: conv1 + conv2 in int8, ip1/ip2
/// fp32. kInt8Full: conv1, conv2 AND ip1 in int8 (ip2 fp32). kFp32Winograd: conv1 + conv2 in fp32
/// through Winograd F(4x4, 5x5) (fewer multiplies, rounding differs from kFp32), the rest as
/// kFp32. Accuracy costs: nn/README.md.
/// kAuto (the Planner's default): kInt8Full where the CPU runs AVX-512 VNNI (~2.6x fp32's images/s
/// there), else kFp32Winograd (~2-3x fp32's images/s on AVX2, score error ~5e-6; without VNNI the
/// int8 paths reach only ~1.5x fp32 on AVX2, at int8's error; bench/RESULTS_nn.md).
enum class Precision { kFp32, kInt8, kInt8Full, kFp32Winograd, kAuto };
inline constexpr EnumEntry<Precision> kPrecisionNames[] = {{"fp32", Precision::kFp32},
                                                           {"int8", Precision::kInt8},
                                                           {"int8_full", Precision::kInt8Full},
                                                           {"fp32_winograd", Precision::kFp32Winograd},
                                                           {"auto", Precision::kAuto}};

/// The network's config (STYLE.md §3). The weights file itself is chosen by the engine.
struct LeNetConfig {
  /// fp32 is the reference; int8 / int8_full cost up to 1.9 % / 4.7 % score error on GPD's
  /// conformance images (nn/README.md) for ~2.3x / ~2.6x the throughput with AVX-512 VNNI
  /// (~1.3x / ~1.6x with AVX2); fp32_winograd costs 5e-6 for ~2-3x on AVX2.
  Precision precision = Precision::kFp32;

  template <class V>
  void VisitFields(V& v) {
    v.Enum("precision", precision, kPrecisionNames);
  }
  void Validate(std::string_view prefix) const;
};

/// Weights packed once for the SIMD kernels (plus the originals for the reference path).
class LeNet {
 public:
  explicit LeNet(LeNetWeights weights);  ///< validates (throws tongs::Error) and packs
  static LeNet FromGpdParams(const std::string& dir) { return LeNet(LoadGpdParams(dir)); }
  static LeNet FromFile(const std::string& path) { return LeNet(LoadWeightFile(path)); }
  ~LeNet();
  LeNet(LeNet&&) noexcept;
  LeNet& operator=(LeNet&&) noexcept;

  const LeNetWeights& weights() const noexcept;
  struct Packed;
  const Packed& packed() const noexcept { return *packed_; }

 private:
  std::unique_ptr<Packed> packed_;
};

/// True if this CPU runs the int8 convolutions with AVX-512 VNNI (otherwise kInt8 uses the AVX2
/// kernels or a portable integer loop, with identical results).
bool Int8HasVnni();

/// The kernels that run kInt8 / kInt8Full, chosen once from the CPU: AVX-512 VNNI (vpdpbusd), else
/// AVX2 (vpdpbusd emulated exactly with vpmaddwd), else portable integer loops. The int32 sums are
/// exact in all three, so a score is bit-identical whichever path runs it (tested). Images/s
/// against fp32 on the same CPU (nn/README.md): VNNI ~2.3x / ~2.6x (int8 / int8_full, Zen 5);
/// AVX2 ~1.3x / ~1.5x (AVX2-only Zen 3); portable 30-45x slower, never worth choosing.
enum class Int8Path { kPortable, kAvx2, kVnni };
inline constexpr EnumEntry<Int8Path> kInt8PathNames[] = {
    {"portable", Int8Path::kPortable}, {"avx2", Int8Path::kAvx2}, {"vnni", Int8Path::kVnni}};
/// The int8 path of this CPU (see Int8Path); `!= Int8Path::kPortable` means int8 runs fast here.
Int8Path ActiveInt8Path();

/// The precision `p` runs as on this CPU: kAuto resolved (see Precision), the others unchanged.
Precision ResolvePrecision(Precision p);

/// Preallocated scratch for ForwardBatch: per-thread activation buffers (~1.6 MB per thread,
/// at most 64) and, for 2+ threads, the ip1 inputs and outputs of one group of up to 128 images
/// shared by the threads (30 KB per image of min(max_batch, 128)). Reserve once for the largest batch and thread count; ForwardBatch then performs
/// no heap allocation. One workspace serves one ForwardBatch call at a time.
class LeNetWorkspace {
 public:
  LeNetWorkspace();
  LeNetWorkspace(std::size_t max_batch, int threads) : LeNetWorkspace() { Reserve(max_batch, threads); }
  ~LeNetWorkspace();
  LeNetWorkspace(LeNetWorkspace&&) noexcept;
  LeNetWorkspace& operator=(LeNetWorkspace&&) noexcept;

  /// Grows (never shrinks) to hold `threads` concurrent chunks; max_batch is kept for reporting.
  void Reserve(std::size_t max_batch, int threads);
  struct Impl;
  Impl& impl() noexcept { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// Scores images[i * stride ...] (uint8 CHW 15x60x60) for i < n: scores[i] = logit1 - logit0;
/// logits (nullable) receives n x 2. Parallel over images through `exec` with fixed chunks.
/// Calls ws.Reserve(n, exec.threads()) (a no-op once sized).
void ForwardBatch(const LeNet& net, const uint8_t* images, std::size_t n, std::size_t stride,
                  float* scores, float* logits, LeNetWorkspace& ws, const Executor& exec,
                  Precision precision = Precision::kFp32);
/// ImageBatch form: scores.size() must be >= images.size (checked; throws tongs::Error).
void ForwardBatch(const LeNet& net, const ImageBatch& images, std::span<float> scores,
                  LeNetWorkspace& ws, const Executor& exec, Precision precision = Precision::kFp32);

/// Every intermediate of one image, GPD's layouts (for tests and debugging).
struct LeNetActivations {
  std::vector<float> conv1;   ///< [20][56][56]
  std::vector<float> pool1;   ///< [20][28][28]
  std::vector<float> conv2;   ///< [50][24][24]
  std::vector<float> pool2;   ///< 7200, GPD flatten order (r*12+q)*50 + c
  std::vector<float> hidden;  ///< 500, after ReLU
  float logits[2] = {0, 0};
  float score = 0;            ///< logits[1] - logits[0]
};

/// The plain scalar reference (one image). Allocates; for tests and as the documentation of the math.
void ForwardReference(const LeNetWeights& weights, const uint8_t* image, LeNetActivations& out);
/// The optimised path (current dispatch target) for one image, exposing its intermediates.
void ForwardActivations(const LeNet& net, const uint8_t* image, LeNetActivations& out,
                        Precision precision = Precision::kFp32);

}  // namespace tongs
