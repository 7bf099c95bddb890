#include "geometry/spatial_index.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "geometry/error.h"

namespace tongs {
namespace {

// (squared distance, index) packed so that integer order is (d2, index) order: d2 >= 0, and the
// bit pattern of a non-negative IEEE float is monotonic in its value.
inline uint64_t DistKey(float d2, uint32_t idx) {
  return (static_cast<uint64_t>(std::bit_cast<uint32_t>(d2)) << 32) | idx;
}
inline float KeyDist(uint64_t key) { return std::bit_cast<float>(static_cast<uint32_t>(key >> 32)); }

// Sorts distinct (d2, index) keys of points within a ball of squared radius r2 into ascending
// order, the order std::sort gives, in O(n) expected time. A counting pass buckets the keys by
// d2 scaled linearly over [0, r2]: a monotone function of d2, so the buckets are in key order
// and only the keys within one bucket need comparing. Points on a surface fill a ball's d2 range
// about uniformly (their count within distance d grows as d^2), so with n / 2 buckets most hold a
// few keys, insertion-sorted; a crowded bucket (a shell of equidistant points) falls back to
// std::sort. On the image neighbourhoods (~3,400 keys) this is 5-8x faster than std::sort, whose
// data-dependent branches mispredict about every other comparison. The scatter buffer and the
// counts live behind the keys in the same vector: no other storage, and once its capacity has
// grown, no allocation.
void SortDistKeys(std::vector<uint64_t>& keys, float r2) {
  constexpr std::size_t kMinKeys = 64, kMaxInsertion = 24;
  const std::size_t n = keys.size();
  const std::size_t buckets = n / 2;
  const float scale = static_cast<float>(buckets) / r2;
  if (n < kMinKeys || !(r2 > 0.0f) || !std::isfinite(scale)) {
    std::sort(keys.begin(), keys.end());
    return;
  }
  keys.resize(2 * n + buckets);
  uint64_t* const src = keys.data();
  uint64_t* const dst = src + n;
  uint64_t* const end = dst + n;  // per bucket: its count, then its next slot, then one past it
  auto bucket = [&](uint64_t key) {
    return std::min(buckets - 1, static_cast<std::size_t>(KeyDist(key) * scale));  // 0 <= d2 <= r2
  };
  for (std::size_t i = 0; i < n; ++i) ++end[bucket(src[i])];  // resize() zeroed the counts
  uint64_t start = 0;
  for (std::size_t b = 0; b < buckets; ++b) {
    const uint64_t count = end[b];
    end[b] = start;
    start += count;
  }
  for (std::size_t i = 0; i < n; ++i) dst[end[bucket(src[i])]++] = src[i];
  std::size_t first = 0;
  for (std::size_t b = 0; b < buckets; ++b) {
    const std::size_t last = end[b];
    if (last - first > kMaxInsertion) {
      std::sort(dst + first, dst + last);
    } else {
      for (std::size_t i = first + 1; i < last; ++i) {
        const uint64_t key = dst[i];
        std::size_t j = i;
        for (; j > first && dst[j - 1] > key; --j) dst[j] = dst[j - 1];
        dst[j] = key;
      }
    }
    first = last;
  }
  std::memcpy(src, dst, n * sizeof(uint64_t));
  keys.resize(n);
}

// Per-thread scratch for the convenience overloads: grows once per thread, then reused.
std::vector<uint64_t>& ThreadScratch() {
  thread_local std::vector<uint64_t> s;
  return s;
}

}  // namespace

void SpatialIndex::Build(const CloudView& cloud, float cell_m) { Build(cloud.x, cloud.y, cloud.z, cloud.n, cell_m); }

void SpatialIndex::Build(const float* x, const float* y, const float* z, std::size_t n, float cell_m) {
  TONGS_CHECK(std::isfinite(cell_m) && cell_m > 0.0f, "SpatialIndex: cell_m must be > 0, got ", cell_m);
  TONGS_CHECK(n == 0 || (x && y && z), "SpatialIndex: null coordinate column with n = ", n);
  TONGS_CHECK(n < std::numeric_limits<uint32_t>::max(), "SpatialIndex: too many points, n = ", n);
  source_n_ = n;

  // Bounding box of the finite points.
  float lo[3] = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                 std::numeric_limits<float>::max()};
  float hi[3] = {-lo[0], -lo[1], -lo[2]};
  std::size_t finite = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(std::isfinite(x[i]) && std::isfinite(y[i]) && std::isfinite(z[i]))) continue;
    ++finite;
    lo[0] = std::min(lo[0], x[i]); hi[0] = std::max(hi[0], x[i]);
    lo[1] = std::min(lo[1], y[i]); hi[1] = std::max(hi[1], y[i]);
    lo[2] = std::min(lo[2], z[i]); hi[2] = std::max(hi[2], z[i]);
  }
  n_ = finite;
  if (finite == 0) {
    nx_ = ny_ = nz_ = 0;
    row_start_.assign(1, 0);
    sx_.clear(); sy_.clear(); sz_.clear(); sidx_.clear(); scx_.clear(); cell_start_.clear();
    cell_ = cell_m;
    inv_cell_ = 1.0f / cell_m;
    return;
  }

  // Grid size; enlarge the cell (x2) until the row table and each axis fit their budgets.
  const std::size_t row_budget = std::max(kMinRowBudget, kRowsPerPoint * finite);
  double cell = cell_m;
  auto cells = [&](int a) { return static_cast<double>(hi[a] - lo[a]) / cell + 1.0; };
  while (cells(0) > kMaxCellsPerAxis || cells(1) > kMaxCellsPerAxis || cells(2) > kMaxCellsPerAxis ||
         std::floor(cells(1)) * std::floor(cells(2)) > static_cast<double>(row_budget))
    cell *= 2.0;
  cell_ = static_cast<float>(cell);
  inv_cell_ = 1.0f / cell_;
  min_x_ = lo[0]; min_y_ = lo[1]; min_z_ = lo[2];
  nx_ = static_cast<int>(std::floor((hi[0] - lo[0]) * inv_cell_)) + 1;
  ny_ = static_cast<int>(std::floor((hi[1] - lo[1]) * inv_cell_)) + 1;
  nz_ = static_cast<int>(std::floor((hi[2] - lo[2]) * inv_cell_)) + 1;
  float max_abs = 0.0f;
  for (int a = 0; a < 3; ++a) max_abs = std::max({max_abs, std::fabs(lo[a]), std::fabs(hi[a])});
  // 1e-5 relative is ~100 ulp of the largest coordinate: far above any rounding in the cell
  // index or slab bounds, far below a millimetre for clouds within a few metres.
  slack_ = 1e-5f * (1.0f + max_abs) + 1e-6f * cell_;

  // Cell of every finite point (clamped: rounding may put a point on the far edge at n).
  cell_x_.resize(n);
  cell_row_.resize(n);
  auto cell_of = [&](float v, float mn, int nc) {
    const int c = static_cast<int>(std::floor((v - mn) * inv_cell_));
    return std::clamp(c, 0, nc - 1);
  };
  for (std::size_t i = 0; i < n; ++i) {
    if (!(std::isfinite(x[i]) && std::isfinite(y[i]) && std::isfinite(z[i]))) {
      cell_row_[i] = -1;
      continue;
    }
    cell_x_[i] = cell_of(x[i], min_x_, nx_);
    cell_row_[i] = cell_of(y[i], min_y_, ny_) + ny_ * cell_of(z[i], min_z_, nz_);
  }

  // Two stable counting-sort passes (LSD): by x cell, then by row => order (row, ix, index).
  tmp_idx_.resize(finite);
  count_.assign(static_cast<std::size_t>(nx_) + 1, 0);
  for (std::size_t i = 0; i < n; ++i)
    if (cell_row_[i] >= 0) ++count_[static_cast<std::size_t>(cell_x_[i]) + 1];
  for (int c = 0; c < nx_; ++c) count_[c + 1] += count_[c];
  for (std::size_t i = 0; i < n; ++i)
    if (cell_row_[i] >= 0) tmp_idx_[count_[cell_x_[i]]++] = static_cast<uint32_t>(i);

  const std::size_t rows = static_cast<std::size_t>(ny_) * static_cast<std::size_t>(nz_);
  row_start_.assign(rows + 1, 0);
  for (uint32_t i : tmp_idx_) ++row_start_[static_cast<std::size_t>(cell_row_[i]) + 1];
  for (std::size_t r = 0; r < rows; ++r) row_start_[r + 1] += row_start_[r];
  // Scatter with a running cursor per row; count_ is reused as the cursor array.
  count_.resize(rows);
  std::copy(row_start_.begin(), row_start_.end() - 1, count_.begin());
  sidx_.resize(finite);
  for (uint32_t i : tmp_idx_) sidx_[count_[static_cast<std::size_t>(cell_row_[i])]++] = i;

  sx_.resize(finite); sy_.resize(finite); sz_.resize(finite); scx_.resize(finite);
  for (std::size_t j = 0; j < finite; ++j) {
    const uint32_t i = sidx_[j];
    sx_[j] = x[i]; sy_[j] = y[i]; sz_[j] = z[i];
    scx_[j] = cell_x_[i];
  }

  // Cell starts per row, within the same budget as the rows.
  const std::size_t stride = static_cast<std::size_t>(nx_) + 1;
  if (rows * stride <= row_budget) {
    cell_start_.assign(rows * stride, 0);
    for (std::size_t j = 0; j < finite; ++j)
      ++cell_start_[static_cast<std::size_t>(cell_row_[sidx_[j]]) * stride + static_cast<std::size_t>(scx_[j]) + 1];
    for (std::size_t r = 0; r < rows; ++r) {
      uint32_t* cs = cell_start_.data() + r * stride;
      cs[0] = row_start_[r];
      for (std::size_t c = 1; c < stride; ++c) cs[c] += cs[c - 1];
    }
  } else {
    cell_start_.clear();
  }
}

void SpatialIndex::RadiusSearch(const Vec3f& q, float r, std::vector<uint32_t>& out, bool sort_by_distance) const {
  const std::size_t base = out.size();
  if (!sort_by_distance) {
    ForEachInRadius(q, r, [&](uint32_t i, float) { out.push_back(i); });
    std::sort(out.begin() + static_cast<std::ptrdiff_t>(base), out.end());
    return;
  }
  std::vector<uint64_t>& keys = ThreadScratch();
  SortedRadiusKeys(q, r, keys);
  for (uint64_t k : keys) out.push_back(static_cast<uint32_t>(k));
}

void SpatialIndex::SortedRadiusKeys(const Vec3f& q, float r, std::vector<uint64_t>& keys) const {
  keys.clear();
  ForEachInRadius(q, r, [&](uint32_t i, float d2) { keys.push_back(DistKey(d2, i)); });
  SortDistKeys(keys, r * r);
}

void SpatialIndex::RadiusSearch(const Vec3f& q, float r, std::vector<uint32_t>& out, std::vector<float>& out_d2,
                                bool sort_by_distance) const {
  std::vector<uint64_t>& keys = ThreadScratch();
  keys.clear();
  ForEachInRadius(q, r, [&](uint32_t i, float d2) { keys.push_back(DistKey(d2, i)); });
  if (sort_by_distance) {
    SortDistKeys(keys, r * r);
  } else {
    std::sort(keys.begin(), keys.end(),
              [](uint64_t a, uint64_t b) { return static_cast<uint32_t>(a) < static_cast<uint32_t>(b); });
  }
  for (uint64_t k : keys) {
    out.push_back(static_cast<uint32_t>(k));
    out_d2.push_back(KeyDist(k));
  }
}

std::size_t SpatialIndex::CountInRadius(const Vec3f& q, float r) const {
  std::size_t c = 0;
  ForEachInRadius(q, r, [&](uint32_t, float) { ++c; });
  return c;
}

void SpatialIndex::Knn(const Vec3f& q, int k, std::vector<uint32_t>& out) const {
  std::vector<float> d2;  // small, per call; hot paths use the scratch overload
  std::vector<uint64_t>& keys = ThreadScratch();
  Knn(q, k, out, d2, keys);
}

void SpatialIndex::Knn(const Vec3f& q, int k, std::vector<uint32_t>& out, std::vector<float>& out_d2,
                       std::vector<uint64_t>& scratch) const {
  const std::size_t kk = k > 0 ? std::min<std::size_t>(static_cast<std::size_t>(k), n_) : 0;
  out.resize(kk);
  out_d2.resize(kk);
  if (scratch.size() < kk) scratch.resize(kk);
  const std::size_t got = Knn(q, std::span<uint32_t>(out.data(), kk), std::span<float>(out_d2.data(), kk),
                              std::span<uint64_t>(scratch.data(), kk));
  out.resize(got);
  out_d2.resize(got);
}

std::size_t SpatialIndex::Knn(const Vec3f& q, std::span<uint32_t> idx, std::span<float> d2, std::span<uint64_t> heap,
                              float hint_radius_m) const {
  const std::size_t k = idx.size();
  TONGS_DASSERT(d2.size() >= k && heap.size() >= k);
  if (k == 0 || n_ == 0 || !q.allFinite()) return 0;
  const std::size_t want = std::min(k, n_);
  // Best-first over rows: rings of rows around the query's (clamped) row, at Chebyshev ring
  // distance rho in (iy, iz). Within a row, points are scanned outward from the query's x cell.
  // With a full heap the k-th distance bounds everything: a ring whose nearest possible row is
  // beyond it ends the search, and a row scan stops at the first cell beyond it. Cost ~ rows and
  // points within the k-th distance, also for isolated points far from the rest (outliers), where
  // a growing-radius search would scan huge balls. Pruning is conservative (slack_), so the
  // result equals KnnBruteForce exactly.
  uint64_t* h = heap.data();
  std::size_t size = 0;
  const float qx = q.x(), qy = q.y(), qz = q.z();
  auto bound2 = [&]() { return size < want ? std::numeric_limits<float>::infinity() : KeyDist(h[0]); };
  auto offer = [&](uint32_t j) {
    const float dd = SquaredDistance(sx_[j], sy_[j], sz_[j], qx, qy, qz);
    const uint64_t key = DistKey(dd, sidx_[j]);
    if (size < want) {
      h[size++] = key;
      std::push_heap(h, h + size);
    } else if (key < h[0]) {
      std::pop_heap(h, h + size);
      h[size - 1] = key;
      std::push_heap(h, h + size);
    }
  };
  auto clamp_cell = [&](float v, float mn, int nc) {
    const float f = std::floor((v - mn) * inv_cell_);
    return f < 0.0f ? 0 : (f >= static_cast<float>(nc - 1) ? nc - 1 : static_cast<int>(f));
  };
  auto gap = [&](float v, float mn, int i) {
    const float lo = mn + static_cast<float>(i) * cell_, hi = lo + cell_;
    const float g = v < lo ? lo - v : (v > hi ? v - hi : 0.0f);
    return std::max(0.0f, g - slack_);
  };
  auto finish = [&]() {
    std::sort_heap(h, h + size);
    for (std::size_t j = 0; j < size; ++j) {
      idx[j] = static_cast<uint32_t>(h[j]);
      d2[j] = KeyDist(h[j]);
    }
    return size;
  };
  if (hint_radius_m > 0.0f && std::isfinite(hint_radius_m)) {
    // The k smallest among the points within the hint radius are the k nearest overall as soon
    // as there are at least k of them. Collected into a stack buffer and selected with
    // nth_element (linear) instead of heap updates; a buffer overflow means a poor hint and
    // falls through to the best-first search.
    constexpr std::size_t kBuf = 1024;
    uint64_t buf[kBuf];
    std::size_t found = 0;
    const float* px = sx_.data();
    const float* py = sy_.data();
    const float* pz = sz_.data();
    const uint32_t* ids = sidx_.data();
    const float r2 = hint_radius_m * hint_radius_m;
    VisitRuns(q, hint_radius_m, [&](std::size_t b, std::size_t e) {
      for (std::size_t j = b; j < e; ++j) {
        const float dd = SquaredDistance(px[j], py[j], pz[j], qx, qy, qz);
        if (dd <= r2) {
          if (found < kBuf) buf[found] = DistKey(dd, ids[j]);
          ++found;
        }
      }
    });
    if (found >= want && found <= kBuf) {
      std::nth_element(buf, buf + (want - 1), buf + found);
      std::sort(buf, buf + want);
      for (std::size_t j = 0; j < want; ++j) {
        idx[j] = static_cast<uint32_t>(buf[j]);
        d2[j] = KeyDist(buf[j]);
      }
      return want;
    }
  }
  const int cy = clamp_cell(qy, min_y_, ny_), cz = clamp_cell(qz, min_z_, nz_);
  const int cxq = clamp_cell(qx, min_x_, nx_);
  const int max_ring = std::max({cy, ny_ - 1 - cy, cz, nz_ - 1 - cz});
  auto scan_row = [&](int iy, int iz) {
    const float gy = gap(qy, min_y_, iy), gz = gap(qz, min_z_, iz);
    const float g2 = gy * gy + gz * gz;
    if (g2 > bound2()) return;
    const std::size_t row = static_cast<std::size_t>(iy) + static_cast<std::size_t>(ny_) * static_cast<std::size_t>(iz);
    const uint32_t b = row_start_[row], e = row_start_[row + 1];
    if (b == e) return;
    const int32_t* cx = scx_.data();
    const uint32_t mid = static_cast<uint32_t>(std::lower_bound(cx + b, cx + e, cxq) - cx);
    for (uint32_t j = mid; j < e; ++j) {  // rightward: cells at or after the query's
      const float lo = min_x_ + static_cast<float>(cx[j]) * cell_;
      const float dx = std::max(0.0f, lo - qx - slack_);
      if (dx * dx + g2 > bound2()) break;
      offer(j);
    }
    for (uint32_t j = mid; j > b; --j) {  // leftward: cells before the query's
      const float hi = min_x_ + static_cast<float>(cx[j - 1] + 1) * cell_;
      const float dx = std::max(0.0f, qx - hi - slack_);
      if (dx * dx + g2 > bound2()) break;
      offer(j - 1);
    }
  };
  for (int ring = 0; ring <= max_ring; ++ring) {
    if (size == want && ring > 0) {
      // Any row of this ring is at least (ring - 1) cells away in y or z.
      const float lb = std::max(0.0f, static_cast<float>(ring - 1) * cell_ - slack_);
      if (lb * lb > bound2()) break;
    }
    const int y0 = cy - ring, y1 = cy + ring, z0 = cz - ring, z1 = cz + ring;
    for (int iz = std::max(z0, 0); iz <= std::min(z1, nz_ - 1); ++iz) {
      if (iz == z0 || iz == z1) {
        for (int iy = std::max(y0, 0); iy <= std::min(y1, ny_ - 1); ++iy) scan_row(iy, iz);
      } else {
        if (y0 >= 0) scan_row(y0, iz);
        if (y1 < ny_ && y1 != y0) scan_row(y1, iz);
      }
    }
  }
  return finish();
}

void RadiusSearchBruteForce(const CloudView& c, const Vec3f& q, float r, std::vector<uint32_t>& out) {
  const float r2 = r * r;
  for (std::size_t i = 0; i < c.n; ++i) {
    if (!(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i]))) continue;
    if (SquaredDistance(c.x[i], c.y[i], c.z[i], q.x(), q.y(), q.z()) <= r2) out.push_back(static_cast<uint32_t>(i));
  }
}

void KnnBruteForce(const CloudView& c, const Vec3f& q, int k, std::vector<uint32_t>& out) {
  out.clear();
  if (k <= 0) return;
  std::vector<uint64_t> keys;
  for (std::size_t i = 0; i < c.n; ++i) {
    if (!(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i]))) continue;
    keys.push_back(DistKey(SquaredDistance(c.x[i], c.y[i], c.z[i], q.x(), q.y(), q.z()), static_cast<uint32_t>(i)));
  }
  std::sort(keys.begin(), keys.end());
  const std::size_t m = std::min<std::size_t>(static_cast<std::size_t>(k), keys.size());
  for (std::size_t j = 0; j < m; ++j) out.push_back(static_cast<uint32_t>(keys[j]));
}

}  // namespace tongs
