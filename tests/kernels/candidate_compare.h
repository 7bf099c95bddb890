// Bitwise comparison of two CandidateBatches over [0, size), column by column.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "kernels/candidate_batch.h"

namespace tongs::test {

template <class T>
inline std::size_t FirstDiff(const AlignedVec<T>& a, const AlignedVec<T>& b, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    if (std::memcmp(&a[i], &b[i], sizeof(T)) != 0) return i;
  return n;
}

/// Empty string when identical; otherwise the first differing column and row.
inline std::string DiffBatches(const CandidateBatch& a, const CandidateBatch& b) {
  if (a.size != b.size) return "size " + std::to_string(a.size) + " vs " + std::to_string(b.size);
  const std::size_t n = a.size;
  std::string out;
  auto col = [&](const char* name, const auto& x, const auto& y) {
    if (!out.empty()) return;
    if (n > 0 && std::memcmp(x.data(), y.data(), n * sizeof(x[0])) != 0)
      out = std::string(name) + " differs first at " + std::to_string(FirstDiff(x, y, n));
  };
  col("sx", a.sx, b.sx); col("sy", a.sy, b.sy); col("sz", a.sz, b.sz);
  col("px", a.px, b.px); col("py", a.py, b.py); col("pz", a.pz, b.pz);
  for (int r = 0; r < 3; ++r) {
    col("approach", a.approach[r], b.approach[r]);
    col("binormal", a.binormal[r], b.binormal[r]);
    col("axis", a.axis[r], b.axis[r]);
  }
  col("bottom", a.bottom_m, b.bottom_m); col("top", a.top_m, b.top_m); col("center", a.center_m, b.center_m);
  col("width", a.width_m, b.width_m); col("depth", a.depth_m, b.depth_m); col("score", a.score, b.score);
  col("sample_index", a.sample_index, b.sample_index); col("cell_index", a.cell_index, b.cell_index);
  col("flags", a.flags, b.flags);
  return out;
}

}  // namespace tongs::test
