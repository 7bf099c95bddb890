// EncoderWorkspace::Impl: the encoder's preallocated scratch (per-slot buffers, grouping of
// candidates by sample). Internal to image_encoder*.cc.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "geometry/aligned.h"
#include "kernels/image_encoder.h"

namespace tongs {

struct EncoderWorkspace::Impl {
  static constexpr std::size_t kVoxelBlock = 8;  ///< jittered shadow points per culling block
  static constexpr std::size_t kShadowList = 1024;  ///< in-box shadow points buffered per flush
  static constexpr std::size_t kBitmapSpare = 4;    ///< words after the bitmap that take the AVX2 kernel's misses
  /// Scratch of one running task; slots are handed out through a lock-free bit mask.
  struct Slot {
    // Neighbourhood of the current sample, gathered once per group (double, SoA).
    AlignedVec<double> px, py, pz, nx, ny, nz;
    AlignedVec<double> h0, h1, h2;  // hand-frame coordinates of every neighbour (current hand)
    // Neighbours inside the image box: unit coordinates, cells, |normal| (float).
    AlignedVec<double> u[3];
    AlignedVec<uint8_t> cell[3];
    AlignedVec<float> an[3];
    std::size_t n_in = 0;
    // Rank-ordered visit of the in-box points (see EncodeHand): pixel, rank within the pixel,
    // visiting order, per-pixel counter (kept zero between views), rank histogram.
    AlignedVec<uint16_t> pix;
    AlignedVec<uint32_t> rank, order, rank_start;
    AlignedVec<uint16_t> cell_count;
    AlignedVec<uint64_t> occ;     // occupancy row masks: [0] neighbours of the current view, [1+v] shadow of view v
    AlignedVec<uint8_t> bytes;    // guarded byte planes for the byte dilation
    // Per-view cell state (GPD's float32 images), zeroed as the view is finalised.
    AlignedVec<float> nstate;        // 3 guarded planes (v0, v1, v2), see PlaneAt
    AlignedVec<double> inv_count;    // 1.0 / k for small counts (exactly the division's value)
    AlignedVec<float> dcount, davg;  // kPlane each, indexed by pixel
    AlignedVec<float> scount, savg;  // 3 views x kPlane (shadow is accumulated for all views at once)
    AlignedVec<float> planes, tmp;   // 5 guarded dilated planes, 1 guarded scratch plane
    // Shadow voxel bitmap over a region of the world voxel grid: rows of (ix, iy), words along iz.
    AlignedVec<uint64_t> bitmap;
    // The bitmap's voxels as jittered points, built once per region (the jitter is keyed by the
    // sample and the voxel, so every hand of the set shares them): lexicographic (ix, iy, iz)
    // order, SoA, padded with NaN to a whole block; per block of kVoxelBlock points the world
    // AABB of its points, so that a hand skips blocks that cannot reach its box.
    AlignedVec<double> vx, vy, vz;
    AlignedVec<double> block_c[3], block_e[3];  // per block: AABB centre and half extent [m]
    AlignedVec<uint32_t> block_hits;            // blocks that can reach the current hand's box (AVX2 kernel)
    AlignedVec<uint32_t> shadow_nn;             // neighbours whose segment can reach the region (AVX2 bitmap)
    AlignedVec<double> seg_p[3];                // their world coordinates, in the same order
    AlignedVec<double> seg_lo, seg_hi;          // the hull of their segments' draws r that some hand can use
    std::size_t n_vox = 0;
    // In-box shadow points of the current hand, in order, before their running-mean updates:
    // per view the pixel (view plane offset included) and the depth coordinate.
    AlignedVec<int32_t> list_pix[3];
    AlignedVec<double> list_z[3];
  };

  std::vector<Slot> slots;
  std::atomic<uint64_t> free_mask{0};
  // Grouping by sample (counting sort, ordered): members of group g are
  // members[group_offsets[g] .. group_offsets[g+1]), candidate order kept.
  AlignedVec<uint32_t> group_offsets, group_sample, members, sample_count;
  std::vector<HandPose> poses;  // widened CandidateBatch poses

  // Sizes the slots were built for.
  int max_neighbours = 0;
  int bitmap_axis = 0;   // voxels per region axis the bitmap holds
  int bitmap_words = 0;  // 64-bit words per (ix, iy) row
  std::size_t max_voxels = 0;  // capacity of vox_iz / vox_off: at most one voxel per draw or per bit
  double voxel_m = 0;
  ImageGeometry geometry;
  double jitter_reach_m = 0;

  void Reserve(const ImageEncoderConfig& config, int n_slots);
  void ReserveCandidates(std::size_t candidates, std::size_t samples);
  void ReservePoses(std::size_t n) {
    if (poses.size() < n) poses.resize(n);
  }
  bool Fits(const ImageEncoderConfig& config) const;
  int Acquire();
  void Release(int slot);
};

namespace encoder_detail {
/// The fast path (image_encoder_fast.cc); inputs already validated.
void EncodeFast(const EncoderInputs& in, std::span<const HandPose> poses,
                const ImageEncoderConfig& config, EncoderWorkspace::Impl& ws, const Executor& exec,
                ImageBatch& out);
/// True when the CPU runs the fast path's AVX2+FMA code (always true off x86).
bool CpuHasFma();
/// Test hook: always take the float dilation path (the byte path must give the same bytes).
void ForceFloatFinalise(bool on);
/// Test hook: never take the AVX-512 kernels (the AVX2 ones must give the same bytes).
void ForceNoAvx512(bool on);
/// True when the fast path runs its AVX-512 kernels on this CPU (and they are not disabled).
bool UsesAvx512();
/// Test and benchmark hook: the highest level of the hot kernels the fast path may take (2 AVX-512,
/// 1 the AVX2 kernels, 0 the AVX2+FMA code before them); the CPU still bounds it. ForceNoAvx512
/// sets the cap to 1 (on) or 2 (off). Every level gives the same bytes.
void CapKernelLevel(int level);
/// The level the fast path runs at now: min(cap, 2 with AVX-512, else 1); 0 off x86-64 GCC.
int KernelLevel();
/// Voxels per axis a single hand's shadow region can span (sizes the bitmap).
int HandRegionAxis(const ImageGeometry& g, const ShadowConfig& s);
}  // namespace encoder_detail

}  // namespace tongs
