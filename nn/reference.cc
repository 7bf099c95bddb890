// The plain scalar reference forward pass (GPD SPEC (d)): the math every fast path is held to.
//
// Summation order (shared with the SIMD kernels so that FMA targets match bit for bit):
//   conv:  acc = bias; for ic, kr, kc: acc = fma(w, x, acc)
//   ip1:   acc = 0; for k in feature order: acc = fma(w, f, acc); then + bias, then ReLU
//   ip2:   acc = 0; for k: acc = fma(w, h, acc); then + bias
#include <algorithm>
#include <cmath>

#include "nn/internal.h"

namespace tongs {
namespace {
using S = LeNetShape;

// Valid 5x5 convolution, CHW in and out.
void ConvRef(const float* in, int in_ch, int in_size, const float* w, const float* b, int out_ch,
             float* out) {
  const int out_size = in_size - S::kK + 1;
  for (int oc = 0; oc < out_ch; ++oc)
    for (int oy = 0; oy < out_size; ++oy)
      for (int ox = 0; ox < out_size; ++ox) {
        float acc = b[oc];
        for (int ic = 0; ic < in_ch; ++ic)
          for (int kr = 0; kr < S::kK; ++kr)
            for (int kc = 0; kc < S::kK; ++kc)
              acc = std::fma(w[((oc * in_ch + ic) * S::kK + kr) * S::kK + kc],
                             in[(ic * in_size + oy + kr) * in_size + ox + kc], acc);
        out[(oc * out_size + oy) * out_size + ox] = acc;
      }
}

// Max pool 2x2 stride 2 over the top-left corners (2i, 2j) (SPEC (d), eigen_classifier.cpp:151).
void PoolRef(const float* in, int ch, int in_size, float* out) {
  const int o = in_size / 2;
  for (int c = 0; c < ch; ++c)
    for (int i = 0; i < o; ++i)
      for (int j = 0; j < o; ++j) {
        const float* p = in + (c * in_size + 2 * i) * in_size + 2 * j;
        out[(c * o + i) * o + j] = std::max(std::max(p[0], p[1]), std::max(p[in_size], p[in_size + 1]));
      }
}

}  // namespace

void ForwardReference(const LeNetWeights& w, const uint8_t* image, LeNetActivations& out) {
  std::vector<float> x(S::kInChannels * S::kInSize * S::kInSize);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(image[i]);  // no scaling
  out.conv1.assign(S::kC1 * S::kC1Size * S::kC1Size, 0.0f);
  out.pool1.assign(S::kC1 * S::kP1Size * S::kP1Size, 0.0f);
  out.conv2.assign(S::kC2 * S::kC2Size * S::kC2Size, 0.0f);
  out.pool2.assign(S::kFlat, 0.0f);
  out.hidden.assign(S::kHidden, 0.0f);
  ConvRef(x.data(), S::kInChannels, S::kInSize, w.conv1_w.data(), w.conv1_b.data(), S::kC1, out.conv1.data());
  PoolRef(out.conv1.data(), S::kC1, S::kC1Size, out.pool1.data());
  ConvRef(out.pool1.data(), S::kC1, S::kP1Size, w.conv2_w.data(), w.conv2_b.data(), S::kC2, out.conv2.data());
  std::vector<float> pool2_chw(S::kFlat);
  PoolRef(out.conv2.data(), S::kC2, S::kC2Size, pool2_chw.data());
  // Flatten in GPD's HWC order: feature (r*12 + q)*50 + c (SPEC (d) row 5).
  constexpr int kP = S::kP2Size * S::kP2Size;
  for (int c = 0; c < S::kC2; ++c)
    for (int rq = 0; rq < kP; ++rq) out.pool2[rq * S::kC2 + c] = pool2_chw[c * kP + rq];
  for (int u = 0; u < S::kHidden; ++u) {
    float acc = 0.0f;
    for (int k = 0; k < S::kFlat; ++k) acc = std::fma(w.ip1_w[static_cast<std::size_t>(k) * S::kHidden + u], out.pool2[k], acc);
    const float h = acc + w.ip1_b[u];
    out.hidden[u] = h > 0.0f ? h : 0.0f;  // ReLU as x86 max(h, 0) computes it (also for -0)
  }
  nn_internal::Ip2(w, out.hidden.data(), out.logits);
  out.score = out.logits[1] - out.logits[0];
}

}  // namespace tongs
