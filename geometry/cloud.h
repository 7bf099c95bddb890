// Cloud: a point cloud in structure-of-arrays form, base frame, metres.
//
// Every column is 64-byte aligned and padded to a multiple of kSimdPad; lanes in [size, padded)
// are zero and never read as data. A cloud can carry several viewpoints (camera origins in the
// base frame); view[i] indexes viewpoints. Normals point toward their point's viewpoint.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "geometry/aligned.h"
#include "geometry/types.h"

namespace tongs {

/// Read-only view of a cloud's columns, the form kernels take (no ownership, no Eigen types).
struct CloudView {
  const float *x = nullptr, *y = nullptr, *z = nullptr;     ///< position [m]
  const float *nx = nullptr, *ny = nullptr, *nz = nullptr;  ///< unit normal (may be null)
  const float* curvature = nullptr;                         ///< surface variation λ0/Σλ (may be null)
  std::size_t n = 0;                                        ///< number of valid points
};

class Cloud {
 public:
  Cloud() = default;
  explicit Cloud(std::size_t n) { Resize(n); }

  /// Sets the logical size; grows storage (padded) only when needed, zeroes the new tail.
  void Resize(std::size_t n);
  /// Ensures capacity for n points without changing size (no allocation below it afterwards).
  void Reserve(std::size_t n);
  void Clear() { Resize(0); }

  std::size_t size() const noexcept { return n_; }
  bool empty() const noexcept { return n_ == 0; }
  std::size_t padded_size() const noexcept { return PadToBlock(n_); }
  std::size_t capacity() const noexcept { return x.size(); }
  bool has_normals() const noexcept { return has_normals_; }
  void set_has_normals(bool v) noexcept { has_normals_ = v; }

  Vec3f point(std::size_t i) const { return {x[i], y[i], z[i]}; }
  Vec3f normal(std::size_t i) const { return {nx[i], ny[i], nz[i]}; }
  void set_point(std::size_t i, const Vec3f& p) { x[i] = p.x(); y[i] = p.y(); z[i] = p.z(); }
  void set_normal(std::size_t i, const Vec3f& v) { nx[i] = v.x(); ny[i] = v.y(); nz[i] = v.z(); }

  /// Appends one point (viewpoint 0, zero normal). Convenience for IO and tests, not hot paths.
  void PushBack(const Vec3f& p, uint16_t view_index = 0);

  /// Keeps the points whose keep[i] is non-zero, in order (stable compaction).
  void Compact(std::span<const uint8_t> keep);

  /// Applies T (e.g. T_base_camera) to points, normals and viewpoints.
  void Transform(const Isometry3& T);

  CloudView view() const {
    return {x.data(), y.data(), z.data(), nx.data(), ny.data(), nz.data(), curvature.data(), n_};
  }

  AlignedVec<float> x, y, z;        ///< position, base frame [m]
  AlignedVec<float> nx, ny, nz;     ///< unit normal, toward the viewpoint
  AlignedVec<float> curvature;      ///< surface variation λ_min / (λ0+λ1+λ2), [0, 1/3]
  AlignedVec<uint16_t> view_index;  ///< index into viewpoints
  std::vector<Vec3f> viewpoints{Vec3f::Zero()};  ///< camera origins, base frame [m]

 private:
  std::size_t n_ = 0;
  bool has_normals_ = false;
};

}  // namespace tongs
