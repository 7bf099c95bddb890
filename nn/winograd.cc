// Winograd F(4x4, 5x5) weight packing: V = G g G^T of every (output, input channel) pair, in
// double, rounded to float once (the kernels are nn/winograd-inl.h, the matrices nn/winograd.h).
#include "nn/internal.h"

namespace tongs::nn_internal {
namespace {

// (G g G^T)[a][b] of g = w[oc][ic] (5x5) at position p = 8a + b of item ic * n_oc + oc,
// layout [p / 16][item][16] (nn/winograd-inl.h); if `flat`, also in layout [p][item] (the
// broadcast weights of the AVX2 conv1 kernel, whose lanes run over tiles); if `by_oc`, also in
// layout [p][ic][n_lanes] for oc < n_lanes (the AVX2 conv2 kernel's, lanes over output channels).
void PackWinoLayer(const std::vector<float>& w, int n_oc, int n_ic, AlignedVec<float>& out,
                   AlignedVec<float>* flat, AlignedVec<float>* by_oc, int n_lanes) {
  constexpr int kA = WinogradF45::kAlpha, kR = WinogradF45::kR;
  const auto& G = kWinograd.g;
  out.assign(static_cast<std::size_t>(n_oc) * n_ic * kWinoPos, 0.0f);
  if (flat) flat->assign(out.size(), 0.0f);
  if (by_oc) by_oc->assign(static_cast<std::size_t>(kWinoPos) * n_ic * n_lanes, 0.0f);
  for (int oc = 0; oc < n_oc; ++oc)
    for (int ic = 0; ic < n_ic; ++ic) {
      const float* g = w.data() + (static_cast<std::size_t>(oc) * n_ic + ic) * kTaps;
      double gg[kA][kR] = {};  // G g
      for (int a = 0; a < kA; ++a)
        for (int kc = 0; kc < kR; ++kc)
          for (int kr = 0; kr < kR; ++kr) gg[a][kc] += G[a][kr] * static_cast<double>(g[kr * kR + kc]);
      const std::size_t items = static_cast<std::size_t>(n_oc) * n_ic;
      const std::size_t item = static_cast<std::size_t>(ic) * n_oc + oc;
      for (int a = 0; a < kA; ++a)
        for (int b = 0; b < kA; ++b) {
          double s = 0.0;
          for (int kc = 0; kc < kR; ++kc) s += gg[a][kc] * G[b][kc];
          const std::size_t p = static_cast<std::size_t>(a * kA + b);
          out[(p / kWinoGroup) * items * kWinoGroup + item * kWinoGroup + p % kWinoGroup] = static_cast<float>(s);
          if (flat) (*flat)[p * items + item] = static_cast<float>(s);
          if (by_oc && oc < n_lanes) (*by_oc)[(p * n_ic + ic) * n_lanes + oc] = static_cast<float>(s);
        }
    }
}

}  // namespace

void PackWinograd(LeNet::Packed& P) {
  PackWinoLayer(P.w.conv1_w, S::kC1, S::kInChannels, P.wino1, &P.wino1t, nullptr, 0);
  PackWinoLayer(P.w.conv2_w, S::kC2, S::kC1, P.wino2, nullptr, &P.wino2c, kWinoOcLanes2);
}

}  // namespace tongs::nn_internal
