// 64-byte aligned, SIMD-padded storage for structure-of-arrays columns.
//
// Columns are padded to a multiple of kSimdPad floats so that kernels can load full vectors
// (AVX-512: 16 x f32) and 16-wide Embree packets past the logical end; the tail is always
// initialised (zero) and marked invalid by the owner's mask. 64 bytes is the AVX-512 vector and
// cache-line size (Highway's aligned_allocator uses 128 to avoid false sharing of adjacent
// allocations; we separate writers by slot ranges instead).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

namespace tongs {

inline constexpr std::size_t kAlignBytes = 64;
inline constexpr std::size_t kSimdPad = 16;  ///< floats per padded block (one AVX-512 vector)

/// Rounds n up to a multiple of kSimdPad.
constexpr std::size_t PadToBlock(std::size_t n) { return (n + kSimdPad - 1) / kSimdPad * kSimdPad; }

template <class T>
struct AlignedAllocator {
  using value_type = T;
  AlignedAllocator() noexcept = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    const std::size_t bytes = (n * sizeof(T) + kAlignBytes - 1) / kAlignBytes * kAlignBytes;
    void* p = ::operator new(bytes, std::align_val_t{kAlignBytes});
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) noexcept { ::operator delete(p, std::align_val_t{kAlignBytes}); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const noexcept { return true; }
};

/// A std::vector with 64-byte aligned storage. Resize once (capacity from config), then reuse.
template <class T>
using AlignedVec = std::vector<T, AlignedAllocator<T>>;

}  // namespace tongs
