// SpatialIndex: a data-oriented grid for exact radius and k-nearest-neighbour search.
//
// Layout ("sorted-row grid"). The bounding box of the cloud is cut into cubic cells of edge
// cell_m(). Points are counting-sorted (stable, two LSD passes) by (row, ix) where a row is one
// (iy, iz) pair, so all points of one row lie contiguously in the sorted arrays, ordered by their
// x cell. A query walks only the rows whose (y, z) slab meets the query sphere, computes the x
// interval of the sphere over that slab, and finds that interval in the row by binary search on
// the x cell column: one contiguous [begin, end) run of points per row. The cost per query is
// O(rows met + points in the runs), not O(cells met), so radii much larger than the cell (the
// 11 cm hand neighbourhood over a 1 cm grid: ~530 rows instead of ~12,000 cells) stay cheap.
//
// Storage is a handful of flat arrays (sorted x/y/z, original index, x cell; CSR row offsets),
// grown only when a frame needs more than any before: after the first frames Build() performs no
// heap allocation. Queries are const and thread-safe.
//
// Exactness. A point q' is reported iff SquaredDistance(p, q) <= r*r with the float expression
// of SquaredDistance() below, the same one RadiusSearchBruteForce() uses, so the fast path and
// the reference return identical sets (tests/geometry/spatial_index_test.cc). Pruning uses a
// slightly inflated radius so float rounding of cell boundaries can never drop a point.
//
// Points with a non-finite coordinate are not indexed (never returned). Kernels-safe: no
// exceptions from queries; Build() checks its arguments (TONGS_CHECK).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/types.h"

namespace tongs {

/// The one distance expression of the index and its references (no FMA contraction: ISO mode).
inline float SquaredDistance(float px, float py, float pz, float qx, float qy, float qz) {
  const float dx = px - qx, dy = py - qy, dz = pz - qz;
  return dx * dx + dy * dy + dz * dz;
}

class SpatialIndex {
 public:
  /// Indexes the points of `cloud` (positions only) with cubic cells of edge cell_m [m]. The
  /// cell is enlarged automatically (by powers of two) when the cloud's extent would need more
  /// than kMaxRows rows or kMaxCellsPerAxis cells per axis, e.g. with far outliers; results
  /// never depend on the cell, only speed. A good cell is about the most common query radius.
  void Build(const CloudView& cloud, float cell_m);
  void Build(const float* x, const float* y, const float* z, std::size_t n, float cell_m);

  /// Appends to `out` the indices of all points p with |p - q| <= r. Order of the appended
  /// part: by index ascending, or by (squared distance, index) when sort_by_distance.
  void RadiusSearch(const Vec3f& q, float r, std::vector<uint32_t>& out,
                    bool sort_by_distance = false) const;
  /// Fills `keys` (cleared first) with the points within r of q as (squared distance, index) keys
  /// in (d2, index) order, nearest first: RadiusSearch's sort_by_distance order, in the caller's
  /// buffer (for parallel callers that must not grow a thread-local one). Index of a key:
  /// static_cast<uint32_t>(key).
  void SortedRadiusKeys(const Vec3f& q, float r, std::vector<uint64_t>& keys) const;
  /// As above, also appending the squared distances [m^2] (same order) to `out_d2`.
  void RadiusSearch(const Vec3f& q, float r, std::vector<uint32_t>& out, std::vector<float>& out_d2,
                    bool sort_by_distance = false) const;

  /// Calls f(uint32_t index, float d2) for every point with d2 = |p - q|^2 <= r^2, in the
  /// index's internal order (by row, then x cell, then index): deterministic, not sorted.
  template <class F>
  void ForEachInRadius(const Vec3f& q, float r, F&& f) const;

  /// Calls f(x, y, z, begin, end) for each contiguous run [begin, end) of stored points (columns
  /// x/y/z in the index's internal order) that may hold points within r of q: a superset of the
  /// ball, deterministic order. For branch-free kernels that mask by SquaredDistance() <= r*r
  /// themselves (a data-dependent branch per candidate mispredicts about half the time).
  template <class F>
  void ForEachRun(const Vec3f& q, float r, F&& f) const {
    const float* px = sx_.data();
    const float* py = sy_.data();
    const float* pz = sz_.data();
    VisitRuns(q, r, [&](std::size_t b, std::size_t e) { f(px, py, pz, b, e); });
  }

  /// As ForEachRun, for the axis-aligned box [lo, hi] (a superset of the points inside it,
  /// conservative like the ball queries): for kernels that gather once for a group of queries.
  template <class F>
  void ForEachRunInBox(const Vec3f& lo, const Vec3f& hi, F&& f) const;

  /// Number of points within r of q (no output buffer).
  std::size_t CountInRadius(const Vec3f& q, float r) const;

  /// Replaces `out` by the min(k, size()) nearest points, ordered by (squared distance, index).
  /// Exact: ties at the k-th distance are broken by the smaller index. The overload with
  /// `out_d2` also returns the squared distances; `scratch` avoids per-call allocation.
  void Knn(const Vec3f& q, int k, std::vector<uint32_t>& out) const;
  void Knn(const Vec3f& q, int k, std::vector<uint32_t>& out, std::vector<float>& out_d2,
           std::vector<uint64_t>& scratch) const;
  /// Allocation-free kNN for kernels: k = idx.size(); writes the min(k, size()) nearest into
  /// idx/d2 (same order as above) and returns that count. `heap` needs >= k entries. Best-first
  /// over rows, so isolated query points (outliers) cost no more than dense ones. hint_radius_m
  /// > 0 first tries a plain radius pass (cheaper when it holds >= k points, e.g. the previous
  /// query's k-th distance for a neighbouring point); the result never depends on the hint.
  std::size_t Knn(const Vec3f& q, std::span<uint32_t> idx, std::span<float> d2, std::span<uint64_t> heap,
                  float hint_radius_m = 0.0f) const;

  std::size_t size() const noexcept { return n_; }        ///< indexed (finite) points
  std::size_t source_size() const noexcept { return source_n_; }  ///< points given to Build
  float cell_m() const noexcept { return cell_; }         ///< effective cell edge [m]
  int rows() const noexcept { return ny_ * nz_; }

  /// Sorted point order: sorted_index()[j] is the original index of the j-th stored point.
  const std::vector<uint32_t>& sorted_index() const noexcept { return sidx_; }

  static constexpr int kMaxCellsPerAxis = 1 << 16;
  static constexpr std::size_t kMinRowBudget = std::size_t{1} << 16;  ///< rows allowed for tiny clouds
  static constexpr std::size_t kRowsPerPoint = 4;  ///< row budget = max(kMinRowBudget, 4 n)

 private:
  // Calls run(begin, end) for each contiguous run of sorted points that may lie within r of q.
  template <class F>
  void VisitRuns(const Vec3f& q, float r, F&& run) const;

  std::size_t n_ = 0, source_n_ = 0;
  float cell_ = 0.0f, inv_cell_ = 0.0f;
  float min_x_ = 0.0f, min_y_ = 0.0f, min_z_ = 0.0f;
  float slack_ = 0.0f;  ///< absolute pruning slack [m] covering float rounding of cell bounds
  int nx_ = 0, ny_ = 0, nz_ = 0;

  std::vector<float> sx_, sy_, sz_;   ///< sorted positions
  std::vector<uint32_t> sidx_;        ///< sorted -> original index
  std::vector<int32_t> scx_;          ///< sorted x cell (non-decreasing within a row)
  std::vector<uint32_t> row_start_;   ///< CSR offsets, rows()+1 entries
  /// Per row, the first sorted point of each x cell (nx+1 entries per row): the same runs as the
  /// binary searches over scx_, without them (~10 % of a hand query's cost). Empty when
  /// rows x (nx+1) exceeds the row budget (then: binary search).
  std::vector<uint32_t> cell_start_;
  // Build scratch (kept to avoid reallocation).
  std::vector<uint32_t> tmp_idx_, count_;
  std::vector<int32_t> cell_x_, cell_row_;
};

/// Plain serial reference: all indices i < n with SquaredDistance(p_i, q) <= r*r, ascending,
/// appended to out. Non-finite points never match.
void RadiusSearchBruteForce(const CloudView& cloud, const Vec3f& q, float r, std::vector<uint32_t>& out);
/// Plain serial reference for Knn: the min(k, finite n) nearest by (squared distance, index).
void KnnBruteForce(const CloudView& cloud, const Vec3f& q, int k, std::vector<uint32_t>& out);

// ---------------------------------------------------------------------------------------------
// Inline query implementation (templates).

template <class F>
void SpatialIndex::VisitRuns(const Vec3f& q, float r, F&& run) const {
  if (n_ == 0 || !(r >= 0.0f) || !std::isfinite(r) || !q.allFinite()) return;
  // Conservative pruning radius: rounding in cell assignment and slab bounds is below slack_.
  const float rp = r * (1.0f + 1e-5f) + slack_;
  const float rp2 = rp * rp;
  auto cell_lo = [&](float v, float mn, int nc) {
    const float f = std::floor((v - mn) * inv_cell_);
    return f < 0.0f ? 0 : (f >= static_cast<float>(nc) ? nc : static_cast<int>(f));
  };
  auto cell_hi = [&](float v, float mn, int nc) {  // -1 when below the grid
    const float f = std::floor((v - mn) * inv_cell_);
    return f < 0.0f ? -1 : (f >= static_cast<float>(nc - 1) ? nc - 1 : static_cast<int>(f));
  };
  // Distance from v to the slab [mn + i c, mn + (i+1) c] along one axis (0 inside).
  auto gap = [&](float v, float mn, int i) {
    const float lo = mn + static_cast<float>(i) * cell_, hi = lo + cell_;
    return v < lo ? lo - v : (v > hi ? v - hi : 0.0f);
  };
  const int iz0 = cell_lo(q.z() - rp, min_z_, nz_), iz1 = cell_hi(q.z() + rp, min_z_, nz_);
  const int iy0 = cell_lo(q.y() - rp, min_y_, ny_), iy1 = cell_hi(q.y() + rp, min_y_, ny_);
  for (int iz = iz0; iz <= iz1; ++iz) {
    const float dz = gap(q.z(), min_z_, iz);
    const float rem_z = rp2 - dz * dz;
    if (rem_z < 0.0f) continue;
    for (int iy = iy0; iy <= iy1; ++iy) {
      const float dy = gap(q.y(), min_y_, iy);
      const float rem = rem_z - dy * dy;
      if (rem < 0.0f) continue;
      const std::size_t row = static_cast<std::size_t>(iy) + static_cast<std::size_t>(ny_) * static_cast<std::size_t>(iz);
      const uint32_t b = row_start_[row], e = row_start_[row + 1];
      if (b == e) continue;
      const float hw = std::sqrt(rem) + slack_;
      const int ix0 = cell_lo(q.x() - hw, min_x_, nx_), ix1 = cell_hi(q.x() + hw, min_x_, nx_);
      if (ix0 > ix1) continue;
      if (!cell_start_.empty()) {  // O(1): the run is [start of cell ix0, start of cell ix1 + 1)
        const uint32_t* cs = cell_start_.data() + row * (static_cast<std::size_t>(nx_) + 1);
        const uint32_t lo = cs[ix0], hi = cs[ix1 + 1];
        if (lo != hi) run(static_cast<std::size_t>(lo), static_cast<std::size_t>(hi));
        continue;
      }
      const int32_t* cx = scx_.data();
      const int32_t* lo = std::lower_bound(cx + b, cx + e, ix0);
      const int32_t* hi = std::upper_bound(lo, cx + e, ix1);
      if (lo != hi) run(static_cast<std::size_t>(lo - cx), static_cast<std::size_t>(hi - cx));
    }
  }
}

template <class F>
void SpatialIndex::ForEachRunInBox(const Vec3f& lo, const Vec3f& hi, F&& f) const {
  if (n_ == 0 || !lo.allFinite() || !hi.allFinite()) return;
  // Same cell arithmetic and slack as VisitRuns: a point inside the box is never missed.
  auto cell_lo = [&](float v, float mn, int nc) {
    const float c = std::floor((v - slack_ - mn) * inv_cell_);
    return c < 0.0f ? 0 : (c >= static_cast<float>(nc) ? nc : static_cast<int>(c));
  };
  auto cell_hi = [&](float v, float mn, int nc) {  // -1 when below the grid
    const float c = std::floor((v + slack_ - mn) * inv_cell_);
    return c < 0.0f ? -1 : (c >= static_cast<float>(nc - 1) ? nc - 1 : static_cast<int>(c));
  };
  const int iz0 = cell_lo(lo.z(), min_z_, nz_), iz1 = cell_hi(hi.z(), min_z_, nz_);
  const int iy0 = cell_lo(lo.y(), min_y_, ny_), iy1 = cell_hi(hi.y(), min_y_, ny_);
  const int ix0 = cell_lo(lo.x(), min_x_, nx_), ix1 = cell_hi(hi.x(), min_x_, nx_);
  if (ix0 > ix1) return;
  const float* px = sx_.data();
  const float* py = sy_.data();
  const float* pz = sz_.data();
  const int32_t* cx = scx_.data();
  for (int iz = iz0; iz <= iz1; ++iz) {
    for (int iy = iy0; iy <= iy1; ++iy) {
      const std::size_t row = static_cast<std::size_t>(iy) + static_cast<std::size_t>(ny_) * static_cast<std::size_t>(iz);
      const uint32_t b = row_start_[row], e = row_start_[row + 1];
      if (b == e) continue;
      const int32_t* first = std::lower_bound(cx + b, cx + e, ix0);
      const int32_t* last = std::upper_bound(first, cx + e, ix1);
      if (first != last)
        f(px, py, pz, static_cast<std::size_t>(first - cx), static_cast<std::size_t>(last - cx));
    }
  }
}

template <class F>
void SpatialIndex::ForEachInRadius(const Vec3f& q, float r, F&& f) const {
  const float r2 = r * r;
  const float qx = q.x(), qy = q.y(), qz = q.z();
  const float* px = sx_.data();
  const float* py = sy_.data();
  const float* pz = sz_.data();
  const uint32_t* idx = sidx_.data();
  VisitRuns(q, r, [&](std::size_t b, std::size_t e) {
    for (std::size_t j = b; j < e; ++j) {
      const float d2 = SquaredDistance(px[j], py[j], pz[j], qx, qy, qz);
      if (d2 <= r2) f(idx[j], d2);
    }
  });
}

}  // namespace tongs
