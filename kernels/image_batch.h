// ImageBatch: GPD's 15-channel 60x60 grasp images, uint8, in the layout the network reads.
//
// Layout: image-major, then channel-planar (CHW): byte (i, c, row, col) at
//   i * kStride + (c * 60 + row) * 60 + col.
// kStride pads 54,000 bytes to a multiple of 64 so every image starts cache-line aligned.
// Channel order and meaning: ../shared/reference/gpd/SPEC.md (c) (view v: 5v+0..2 |normal|,
// 5v+3 depth, 5v+4 shadow). GPD's own memory layout (HWC, CV_8UC15) differs only by transpose.
#pragma once

#include <cstddef>
#include <cstdint>

#include "geometry/aligned.h"

namespace tongs {

struct ImageBatch {
  static constexpr int kSize = 60;       ///< pixels per side
  static constexpr int kChannels = 15;
  static constexpr std::size_t kPlane = kSize * kSize;              ///< 3,600
  static constexpr std::size_t kBytes = kChannels * kPlane;         ///< 54,000
  static constexpr std::size_t kStride = (kBytes + 63) / 64 * 64;   ///< 54,016

  AlignedVec<uint8_t> data;  ///< capacity * kStride bytes
  std::size_t size = 0;      ///< images in use

  void Reserve(std::size_t capacity) {
    if (capacity * kStride > data.size()) data.resize(capacity * kStride);
  }
  std::size_t capacity() const noexcept { return data.size() / kStride; }
  uint8_t* image(std::size_t i) noexcept { return data.data() + i * kStride; }
  const uint8_t* image(std::size_t i) const noexcept { return data.data() + i * kStride; }
  uint8_t& at(std::size_t i, int c, int row, int col) noexcept {
    return data[i * kStride + (static_cast<std::size_t>(c) * kSize + row) * kSize + col];
  }
  uint8_t at(std::size_t i, int c, int row, int col) const noexcept {
    return data[i * kStride + (static_cast<std::size_t>(c) * kSize + row) * kSize + col];
  }
};

}  // namespace tongs
