#include "geometry/voxel.h"

#include <algorithm>
#include <bit>
#include <limits>
#include <map>
#include <tuple>

#include "geometry/error.h"
#include "geometry/simd.h"

namespace tongs {

void VoxelConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(leaf_m) && leaf_m > 0.0f, p, "leaf_m must be > 0, got ", leaf_m);
}

void VoxelWorkspace::Reserve(std::size_t n) {
  key.reserve(n); key_tmp.reserve(n);
  order.reserve(n); order_tmp.reserve(n);
  voxel_start.reserve(n + 1);
  hist.reserve(std::size_t{3} << 13);  // the packed sort's histograms: up to 3 passes of up to 13 bits
  ox.reserve(PadToBlock(n)); oy.reserve(PadToBlock(n)); oz.reserve(PadToBlock(n));
  oview.reserve(n);
}

namespace {

constexpr int64_t kMaxVoxelsPerAxis = int64_t{1} << 21;  // 3 x 21 bits fit one uint64 key
constexpr std::size_t kGrain = 4096;

struct Extent {
  float min[3];
  int64_t dims[3];
};

Extent ComputeExtent(const Cloud& c, float leaf_m) {
  Extent e{};
  const float* col[3] = {c.x.data(), c.y.data(), c.z.data()};
  for (int a = 0; a < 3; ++a) {
    float lo = std::numeric_limits<float>::max(), hi = -lo;
    for (std::size_t i = 0; i < c.size(); ++i) {
      lo = std::min(lo, col[a][i]);
      hi = std::max(hi, col[a][i]);
    }
    e.min[a] = lo;
    e.dims[a] = VoxelCoord(hi, lo, leaf_m) + 1;
    TONGS_CHECK(e.dims[a] <= kMaxVoxelsPerAxis, "voxel grid: cloud extent ", hi - lo, " m over leaf_m ", leaf_m,
                " needs more than 2^21 voxels per axis (crop the workspace first)");
  }
  return e;
}

// Packed words key << 32 | index of points [b, e) (keys below 2^32, so every coordinate and the
// linear key fit 32 bits; each coordinate is VoxelCoord's floor((v - min) / leaf), exact in any
// width). Cloned per ISA: with AVX2 / AVX-512 the floor and the division run 8 / 16 wide.
TONGS_TARGET_CLONES("avx512f", "avx2", "default") void PackedKeys(
    const float* __restrict x, const float* __restrict y, const float* __restrict z, std::size_t b, std::size_t e,
    float min_x, float min_y, float min_z, uint32_t dim_x, uint32_t dim_y, float leaf_m, uint64_t* __restrict out) {
  for (std::size_t i = b; i < e; ++i) {
    const uint32_t ix = static_cast<uint32_t>(static_cast<int32_t>(std::floor((x[i] - min_x) / leaf_m)));
    const uint32_t iy = static_cast<uint32_t>(static_cast<int32_t>(std::floor((y[i] - min_y) / leaf_m)));
    const uint32_t iz = static_cast<uint32_t>(static_cast<int32_t>(std::floor((z[i] - min_z) / leaf_m)));
    const uint32_t key = ix + dim_x * (iy + dim_y * iz);
    out[i] = static_cast<uint64_t>(key) << 32 | static_cast<uint64_t>(i);
  }
}

}  // namespace

std::size_t VoxelDownsample(Cloud& c, float leaf_m, const Executor& exec, VoxelWorkspace& ws,
                            const Deadline& deadline) {
  TONGS_CHECK(std::isfinite(leaf_m) && leaf_m > 0.0f, "voxel grid: leaf_m must be > 0, got ", leaf_m);
  const std::size_t n = c.size();
  if (n == 0) return 0;
  const Extent e = ComputeExtent(c, leaf_m);
  ws.key.resize(n);
  ws.key_tmp.resize(n);
  // Sorted (key, index) pairs end up in `sorted`: key_at(j), index_at(j).
  const uint64_t* sorted = nullptr;
  const uint32_t* sorted_order = nullptr;
  const uint64_t voxels = static_cast<uint64_t>(e.dims[0]) * static_cast<uint64_t>(e.dims[1]) *
                          static_cast<uint64_t>(e.dims[2]);
  const bool packed = voxels <= (uint64_t{1} << 32) && n <= std::numeric_limits<uint32_t>::max();
  if (packed) {
    // Keys below 2^32 (a 3 m x 3 m x 1.5 m box at 3 mm needs 29 bits): one 64-bit word per point,
    // key << 32 | index, radix-sorted on the key bits only. Same order as the general path (LSD
    // radix is stable and the words start in index order), a third of its memory traffic: one
    // array of 8 bytes instead of 8 + 4, and 2 passes of up to 13 bits for keys of up to 26 bits
    // (3 passes of 10-11 beyond). Measured on milk_cartoon (210753 points, 26-bit keys): see
    // bench/RESULTS_geometry.md.
    exec.ForEach(n, kGrain, [&](std::size_t b, std::size_t end) {
      PackedKeys(c.x.data(), c.y.data(), c.z.data(), b, end, e.min[0], e.min[1], e.min[2],
                 static_cast<uint32_t>(e.dims[0]), static_cast<uint32_t>(e.dims[1]), leaf_m, ws.key.data());
    });
    const int bits = std::bit_width(voxels - 1);
    const int passes = (bits + 12) / 13;
    const int digit = passes > 0 ? (bits + passes - 1) / passes : 0;
    const std::size_t buckets = std::size_t{1} << digit;
    ws.hist.resize(buckets);
    uint64_t* src = ws.key.data();
    uint64_t* dst = ws.key_tmp.data();
    // Every pass's histogram from one read of the keys (a digit's counts do not depend on the
    // order the earlier passes left), then one scatter per pass.
    const uint64_t mask = buckets - 1;
    ws.hist.assign(buckets * static_cast<std::size_t>(passes), 0u);
    for (std::size_t i = 0; i < n; ++i)
      for (int p = 0; p < passes; ++p) ++ws.hist[static_cast<std::size_t>(p) * buckets + ((src[i] >> (32 + p * digit)) & mask)];
    for (int p = 0; p < passes; ++p) {
      if (deadline.Expired()) return n;  // the cloud is still the input
      const int shift = 32 + p * digit;
      uint32_t* hist = ws.hist.data() + static_cast<std::size_t>(p) * buckets;
      uint32_t sum = 0;
      for (std::size_t bk = 0; bk < buckets; ++bk) {
        const uint32_t h = hist[bk];
        hist[bk] = sum;
        sum += h;
      }
      for (std::size_t i = 0; i < n; ++i) dst[hist[(src[i] >> shift) & mask]++] = src[i];
      std::swap(src, dst);
    }
    sorted = src;
  } else {
    ws.order.resize(n);
    ws.order_tmp.resize(n);
    // Keys per point (parallel, slot i).
    exec.ForEach(n, kGrain, [&](std::size_t b, std::size_t end) {
      for (std::size_t i = b; i < end; ++i) {
        const uint64_t ix = static_cast<uint64_t>(VoxelCoord(c.x[i], e.min[0], leaf_m));
        const uint64_t iy = static_cast<uint64_t>(VoxelCoord(c.y[i], e.min[1], leaf_m));
        const uint64_t iz = static_cast<uint64_t>(VoxelCoord(c.z[i], e.min[2], leaf_m));
        ws.key[i] = ix + static_cast<uint64_t>(e.dims[0]) * (iy + static_cast<uint64_t>(e.dims[1]) * iz);
        ws.order[i] = static_cast<uint32_t>(i);
      }
    });
    // Stable LSD radix sort of (key, index) by key, 11-bit digits, only as many passes as the
    // largest key needs. Stability keeps each voxel's points in index order, so centroid sums
    // have a fixed order.
    uint64_t max_key = 0;
    for (std::size_t i = 0; i < n; ++i) max_key = std::max(max_key, ws.key[i]);
    constexpr int kBits = 11;
    constexpr std::size_t kBuckets = std::size_t{1} << kBits;
    ws.hist.resize(kBuckets);
    for (int shift = 0; shift < 64 && (shift == 0 || (max_key >> shift) != 0); shift += kBits) {
      if (deadline.Expired()) return n;  // the cloud is still the input
      std::fill(ws.hist.begin(), ws.hist.end(), 0u);
      for (std::size_t i = 0; i < n; ++i) ++ws.hist[(ws.key[i] >> shift) & (kBuckets - 1)];
      uint32_t sum = 0;
      for (std::size_t bk = 0; bk < kBuckets; ++bk) {
        const uint32_t h = ws.hist[bk];
        ws.hist[bk] = sum;
        sum += h;
      }
      for (std::size_t i = 0; i < n; ++i) {
        const uint32_t dst = ws.hist[(ws.key[i] >> shift) & (kBuckets - 1)]++;
        ws.key_tmp[dst] = ws.key[i];
        ws.order_tmp[dst] = ws.order[i];
      }
      ws.key.swap(ws.key_tmp);
      ws.order.swap(ws.order_tmp);
    }
    sorted = ws.key.data();
    sorted_order = ws.order.data();
  }
  auto key_at = [&](std::size_t j) { return packed ? sorted[j] >> 32 : sorted[j]; };
  auto index_at = [&](std::size_t j) {
    return packed ? static_cast<uint32_t>(sorted[j]) : sorted_order[j];
  };
  // Voxel boundaries in sorted order.
  ws.voxel_start.clear();
  if (packed) {
    uint64_t prev = ~uint64_t{0};
    for (std::size_t j = 0; j < n; ++j) {
      const uint64_t key = sorted[j] >> 32;
      if (key != prev) ws.voxel_start.push_back(static_cast<uint32_t>(j));
      prev = key;
    }
  } else {
    for (std::size_t j = 0; j < n; ++j)
      if (j == 0 || key_at(j) != key_at(j - 1)) ws.voxel_start.push_back(static_cast<uint32_t>(j));
  }
  if (deadline.Expired()) return n;
  const std::size_t m = ws.voxel_start.size();
  ws.voxel_start.push_back(static_cast<uint32_t>(n));
  ws.ox.resize(m); ws.oy.resize(m); ws.oz.resize(m); ws.oview.resize(m);
  // Centroids (parallel over voxels; each voxel summed serially in index order, double).
  exec.ForEach(m, 1024, [&](std::size_t b, std::size_t end) {
    for (std::size_t v = b; v < end; ++v) {
      double sx = 0, sy = 0, sz = 0;
      const uint32_t s = ws.voxel_start[v], t = ws.voxel_start[v + 1];
      for (uint32_t j = s; j < t; ++j) {
        const uint32_t i = index_at(j);
        sx += c.x[i]; sy += c.y[i]; sz += c.z[i];
      }
      const double inv = 1.0 / (t - s);
      ws.ox[v] = static_cast<float>(sx * inv);
      ws.oy[v] = static_cast<float>(sy * inv);
      ws.oz[v] = static_cast<float>(sz * inv);
      ws.oview[v] = c.view_index[index_at(s)];
    }
  });
  c.Resize(m);
  std::copy(ws.ox.begin(), ws.ox.begin() + static_cast<std::ptrdiff_t>(m), c.x.begin());
  std::copy(ws.oy.begin(), ws.oy.begin() + static_cast<std::ptrdiff_t>(m), c.y.begin());
  std::copy(ws.oz.begin(), ws.oz.begin() + static_cast<std::ptrdiff_t>(m), c.z.begin());
  std::copy(ws.oview.begin(), ws.oview.begin() + static_cast<std::ptrdiff_t>(m), c.view_index.begin());
  std::fill(c.nx.begin(), c.nx.begin() + static_cast<std::ptrdiff_t>(m), 0.0f);
  std::fill(c.ny.begin(), c.ny.begin() + static_cast<std::ptrdiff_t>(m), 0.0f);
  std::fill(c.nz.begin(), c.nz.begin() + static_cast<std::ptrdiff_t>(m), 0.0f);
  std::fill(c.curvature.begin(), c.curvature.begin() + static_cast<std::ptrdiff_t>(m), 0.0f);
  c.set_has_normals(false);
  return m;
}

Cloud VoxelDownsampleReference(const Cloud& c, float leaf_m) {
  Cloud out;
  if (c.empty()) return out;
  const Extent e = ComputeExtent(c, leaf_m);
  struct Acc {
    double sx = 0, sy = 0, sz = 0;
    std::size_t n = 0;
    uint16_t view = 0;
  };
  // Ordered by (iz, iy, ix): the same order as the linear key ix + nx (iy + ny iz).
  std::map<std::tuple<int64_t, int64_t, int64_t>, Acc> voxels;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const auto k = std::make_tuple(VoxelCoord(c.z[i], e.min[2], leaf_m), VoxelCoord(c.y[i], e.min[1], leaf_m),
                                   VoxelCoord(c.x[i], e.min[0], leaf_m));
    Acc& a = voxels[k];
    if (a.n == 0) a.view = c.view_index[i];
    a.sx += c.x[i]; a.sy += c.y[i]; a.sz += c.z[i];
    ++a.n;
  }
  out.Resize(voxels.size());
  out.viewpoints = c.viewpoints;
  std::size_t o = 0;
  for (const auto& [k, a] : voxels) {
    const double inv = 1.0 / static_cast<double>(a.n);
    out.x[o] = static_cast<float>(a.sx * inv);
    out.y[o] = static_cast<float>(a.sy * inv);
    out.z[o] = static_cast<float>(a.sz * inv);
    out.view_index[o] = a.view;
    ++o;
  }
  return out;
}

}  // namespace tongs
