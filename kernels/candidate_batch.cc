#include "kernels/candidate_batch.h"

#include <algorithm>

#include "geometry/error.h"

namespace tongs {

namespace {
template <class F>
void ForEachColumn(CandidateBatch& b, F&& f) {
  for (auto* c : {&b.sx, &b.sy, &b.sz, &b.px, &b.py, &b.pz, &b.approach[0], &b.approach[1], &b.approach[2],
                  &b.binormal[0], &b.binormal[1], &b.binormal[2], &b.axis[0], &b.axis[1], &b.axis[2],
                  &b.bottom_m, &b.top_m, &b.center_m, &b.width_m, &b.depth_m, &b.score})
    f(*c);
  f(b.sample_index);
  f(b.cell_index);
  f(b.flags);
}
}  // namespace

void CandidateBatch::Reserve(std::size_t cap) {
  cap = PadToBlock(cap);
  if (cap <= capacity()) return;
  ForEachColumn(*this, [cap](auto& c) { c.resize(cap); });
}

void CandidateBatch::Resize(std::size_t n) {
  TONGS_DASSERT(n <= capacity());
  size = n;
  const std::size_t end = std::min(capacity(), PadToBlock(n));
  std::fill(flags.begin() + static_cast<std::ptrdiff_t>(n), flags.begin() + static_cast<std::ptrdiff_t>(end),
            uint8_t{0});
}

void CandidateBatch::CopyFrom(std::size_t i, const CandidateBatch& s, std::size_t j) {
  sx[i] = s.sx[j]; sy[i] = s.sy[j]; sz[i] = s.sz[j];
  px[i] = s.px[j]; py[i] = s.py[j]; pz[i] = s.pz[j];
  for (int r = 0; r < 3; ++r) {
    approach[r][i] = s.approach[r][j];
    binormal[r][i] = s.binormal[r][j];
    axis[r][i] = s.axis[r][j];
  }
  bottom_m[i] = s.bottom_m[j]; top_m[i] = s.top_m[j]; center_m[i] = s.center_m[j];
  width_m[i] = s.width_m[j]; depth_m[i] = s.depth_m[j]; score[i] = s.score[j];
  sample_index[i] = s.sample_index[j]; cell_index[i] = s.cell_index[j]; flags[i] = s.flags[j];
}

}  // namespace tongs
