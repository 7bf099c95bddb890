#include "geometry/cloud.h"

#include <algorithm>

#include "geometry/error.h"

namespace tongs {

void Cloud::Reserve(std::size_t n) {
  const std::size_t cap = PadToBlock(n);
  if (cap <= x.size()) return;
  for (auto* c : {&x, &y, &z, &nx, &ny, &nz, &curvature}) c->resize(cap, 0.0f);
  view_index.resize(cap, 0);
}

void Cloud::Resize(std::size_t n) {
  Reserve(n);
  // Zero the tail so padded SIMD lanes read defined values.
  const std::size_t end = PadToBlock(std::max(n, n_));
  if (n < end) {
    for (auto* c : {&x, &y, &z, &nx, &ny, &nz, &curvature})
      std::fill(c->begin() + static_cast<std::ptrdiff_t>(n), c->begin() + static_cast<std::ptrdiff_t>(end), 0.0f);
    std::fill(view_index.begin() + static_cast<std::ptrdiff_t>(n),
              view_index.begin() + static_cast<std::ptrdiff_t>(end), uint16_t{0});
  }
  n_ = n;
}

void Cloud::PushBack(const Vec3f& p, uint16_t vi) {
  const std::size_t i = n_;
  if (i + 1 > x.size()) Reserve(std::max<std::size_t>(2 * x.size(), 1024));
  Resize(i + 1);
  set_point(i, p);
  view_index[i] = vi;
}

void Cloud::Compact(std::span<const uint8_t> keep) {
  TONGS_DASSERT(keep.size() >= n_);
  std::size_t o = 0;
  for (std::size_t i = 0; i < n_; ++i) {
    if (!keep[i]) continue;
    x[o] = x[i]; y[o] = y[i]; z[o] = z[i];
    nx[o] = nx[i]; ny[o] = ny[i]; nz[o] = nz[i];
    curvature[o] = curvature[i];
    view_index[o] = view_index[i];
    ++o;
  }
  Resize(o);
}

void Cloud::Transform(const Isometry3& T) {
  const Isometry3f Tf = T.cast<float>();
  const Mat3f R = Tf.linear();
  for (std::size_t i = 0; i < n_; ++i) {
    set_point(i, Tf * point(i));
    if (has_normals_) set_normal(i, R * normal(i));
  }
  for (auto& v : viewpoints) v = Tf * v;
}

}  // namespace tongs
