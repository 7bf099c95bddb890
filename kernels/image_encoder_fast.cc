// Fast path of the image encoder (kernels/image_encoder.h): candidates grouped by sample, one
// group per task, per-slot preallocated scratch, and the shadow built only where it can reach
// an image box. Byte-identical to EncodeImagesReference (tests/kernels/encoder_test.cc).
//
// Arithmetic: GPD's results depend on FMAs its -mfma build contracts (SPEC (c)), so this file is
// compiled for AVX2+FMA on x86-64 (one target for the whole batch, STYLE.md §6) with implicit
// contraction off and every FMA written as __builtin_fma; a CPU without FMA takes the reference.
//
// Where the time goes (GPD: 76% in the shadow's hash set). The shadow here:
//  1. per sample (= hand set), the union over its hands of the world-voxel AABB of the image box
//     grown by the largest jitter reach (clamp * sigma * sqrt 3): a voxel outside it cannot put
//     its point into any of the boxes, so it cannot change any image;
//  2. a neighbour whose whole segment [p, p + L] truncates to voxels outside that region is
//     skipped without drawing (truncation is monotone along the segment); the others draw their
//     `steps` values (4 per 64-bit word, GPD's 15-bit resolution) and set bits of a dense bitmap
//     over the region: the dedup of GPD's hash set without hashing;
//  3. per hand, the set bits inside its own AABB are visited in lexicographic (ix, iy, iz) order,
//     the same order as the reference's sorted set, corner-tested against the grown box, then
//     jittered and binned exactly like the reference.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "geometry/error.h"
#include "kernels/image_encoder.h"
#include "kernels/image_encoder_internal.h"
#include "kernels/image_encoder_workspace.h"

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TONGS_ENC_X86 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
#pragma GCC optimize("fp-contract=off")
#elif defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#endif

namespace tongs::encoder_detail {
namespace {

inline double Fma(double a, double b, double c) { return __builtin_fma(a, b, c); }
inline float Fmaf(float a, float b, float c) { return __builtin_fmaf(a, b, c); }

struct Box {
  double bottom, top, ylo, yhi, zlo, zhi;  // strict bounds, GPD's expressions
  double depth, outer, half_outer, height, double_height;
  Box(const HandPose& p, const ImageGeometry& g) {
    half_outer = g.outer_diameter_m / 2.0;
    double_height = 2.0 * g.half_height_m;
    bottom = p.bottom_m;
    top = p.bottom_m + g.depth_m;
    ylo = p.center_m - half_outer;
    yhi = p.center_m + half_outer;
    zlo = -1.0 * g.half_height_m;
    zhi = g.half_height_m;
    depth = g.depth_m;
    outer = g.outer_diameter_m;
    height = g.half_height_m;
  }
  bool Inside(double x, double y, double z) const {
    return x > bottom && x < top && y > ylo && y < yhi && z > zlo && z < zhi;
  }
};

inline int Cell(double u) {
  const double cellsize = 1.0 / static_cast<double>(kSize);
  const int c = static_cast<int>(std::floor(u / cellsize));
  return c < kSize - 1 ? c : kSize - 1;
}

// Integer voxel AABB [lo, hi] (inclusive) of a hand's image box grown by `reach` [m].
struct IBox {
  int lo[3], hi[3];
};
IBox HandVoxelBox(const HandPose& p, const ImageGeometry& g, double reach, double voxel) {
  const double hc[3] = {p.bottom_m + g.depth_m / 2.0, p.center_m, 0.0};
  const double he[3] = {g.depth_m / 2.0 + reach, g.outer_diameter_m / 2.0 + reach, g.half_height_m + reach};
  IBox b;
  for (int w = 0; w < 3; ++w) {
    double c = p.sample[w], e = 1e-9;
    for (int i = 0; i < 3; ++i) {
      c += p.R(w, i) * hc[i];
      e += std::fabs(p.R(w, i)) * he[i];
    }
    b.lo[w] = static_cast<int>(std::floor((c - e) / voxel)) - 1;
    b.hi[w] = static_cast<int>(std::floor((c + e) / voxel)) + 1;
  }
  return b;
}

// Shadow cell state of the three views of one hand.
inline void AccumulateShadow(EncoderWorkspace::Impl::Slot& s, const double u[3]) {
  const int c0 = Cell(u[0]), c1 = Cell(u[1]), c2 = Cell(u[2]);
  const int vi[3] = {c0, c2, c2}, hi[3] = {c1, c1, c0};
  const double z[3] = {u[2], u[0], u[1]};
  for (int v = 0; v < 3; ++v) {
    const int pix = v * kPlane + (kSize - 1 - vi[v]) * kSize + hi[v];
    float& cnt = s.scount[pix];
    float& avg = s.savg[pix];
    cnt = static_cast<float>(static_cast<double>(cnt) + 1.0);
    const double a = avg;
    avg = static_cast<float>(Fma(z[v] - a, 1.0 / static_cast<double>(cnt), a));
  }
}

struct HandCtx {
  const HandPose* pose;
  Box box;
  double R[3][3];  // R[r][i] = R(r, i)
};

inline void ShadowPoint(EncoderWorkspace::Impl::Slot& s, const HandCtx& h, double x, double y, double z) {
  const double d0 = x - h.pose->sample[0], d1 = y - h.pose->sample[1], d2 = z - h.pose->sample[2];
  double hp[3];
  for (int i = 0; i < 3; ++i) hp[i] = Fma(h.R[2][i], d2, Fma(h.R[1][i], d1, h.R[0][i] * d0));
  if (!h.box.Inside(hp[0], hp[1], hp[2])) return;
  const double u[3] = {(hp[0] - h.box.bottom) / h.box.depth, (hp[1] - h.box.ylo) / h.box.outer,
                       (hp[2] + h.box.height) / h.box.double_height};
  AccumulateShadow(s, u);
}

// 3x3 max with the outside ignored, separable (max is exact, so order does not matter).
void Dilate(float* p, float* tmp) {
  for (int r = 0; r < kSize; ++r) {
    const float* a = p + r * kSize;
    float* t = tmp + r * kSize;
    t[0] = std::max(a[0], a[1]);
    for (int c = 1; c < kSize - 1; ++c) t[c] = std::max(std::max(a[c - 1], a[c]), a[c + 1]);
    t[kSize - 1] = std::max(a[kSize - 2], a[kSize - 1]);
  }
  for (int c = 0; c < kSize; ++c) p[c] = std::max(tmp[c], tmp[kSize + c]);
  for (int r = 1; r < kSize - 1; ++r)
    for (int c = 0; c < kSize; ++c)
      p[r * kSize + c] = std::max(std::max(tmp[(r - 1) * kSize + c], tmp[r * kSize + c]), tmp[(r + 1) * kSize + c]);
  for (int c = 0; c < kSize; ++c)
    p[(kSize - 1) * kSize + c] = std::max(tmp[(kSize - 2) * kSize + c], tmp[(kSize - 1) * kSize + c]);
}

// cv::normalize(NORM_MINMAX) + convertTo(CV_8U, 255), see NormalizeRef in image_encoder.cc.
void Normalize(const float* planes, int nch, bool rtype_is_32f, uint8_t* out) {
  float fmin = planes[0], fmax = planes[0];
  for (int i = 0; i < nch * kPlane; ++i) {
    fmin = std::min(fmin, planes[i]);
    fmax = std::max(fmax, planes[i]);
  }
  const double smin = fmin, smax = fmax;
  double scale = 1.0 * (smax - smin > 2.220446049250313e-16 ? 1.0 / (smax - smin) : 0.0);
  double shift;
  if (rtype_is_32f) {
    scale = static_cast<float>(scale);
    shift = static_cast<double>(0.0f) - static_cast<double>(static_cast<float>(smin * scale));
  } else {
    shift = 0.0 - smin * scale;
  }
  const float a = static_cast<float>(scale), b = static_cast<float>(shift);
  constexpr float kMagic = 12582912.0f;  // 1.5 * 2^23: x + kMagic - kMagic rounds half to even
  for (int i = 0; i < nch * kPlane; ++i) {
    const float s = Fmaf(planes[i], a, b) * 255.0f;
    float r = (s + kMagic) - kMagic;
    r = std::min(std::max(r, 0.0f), 255.0f);
    out[i] = static_cast<uint8_t>(static_cast<int>(r));
  }
}

void EncodeHand(const EncoderInputs& in, const HandPose& pose, const ImageEncoderConfig& cfg,
                EncoderWorkspace::Impl::Slot& s, std::size_t n_nn, const IBox* region,
                const IBox* hand_box, const DrawStream* jitter, uint8_t* img) {
  HandCtx h{&pose, Box(pose, cfg.geometry), {}};
  for (int r = 0; r < 3; ++r)
    for (int i = 0; i < 3; ++i) h.R[r][i] = pose.R(r, i);
  const double s0 = pose.sample[0], s1 = pose.sample[1], s2 = pose.sample[2];

  // 1. All neighbours to the hand frame (streaming, vectorised).
  {
    const double* px = s.px.data();
    const double* py = s.py.data();
    const double* pz = s.pz.data();
    double* h0 = s.h0.data();
    double* h1 = s.h1.data();
    double* h2 = s.h2.data();
    const double a0 = h.R[0][0], a1 = h.R[1][0], a2 = h.R[2][0];
    const double b0 = h.R[0][1], b1 = h.R[1][1], b2 = h.R[2][1];
    const double c0 = h.R[0][2], c1 = h.R[1][2], c2 = h.R[2][2];
    for (std::size_t k = 0; k < n_nn; ++k) {
      const double d0 = px[k] - s0, d1 = py[k] - s1, d2 = pz[k] - s2;
      h0[k] = Fma(a2, d2, Fma(a1, d1, a0 * d0));
      h1[k] = Fma(b2, d2, Fma(b1, d1, b0 * d0));
      h2[k] = Fma(c2, d2, Fma(c1, d1, c0 * d0));
    }
  }
  // 2. Box crop in neighbour order: unit coordinates, cells, |normal|.
  std::size_t n_in = 0;
  for (std::size_t k = 0; k < n_nn; ++k) {
    const double x = s.h0[k], y = s.h1[k], z = s.h2[k];
    if (!h.box.Inside(x, y, z)) continue;
    const double nx = s.nx[k], ny = s.ny[k], nz = s.nz[k];
    for (int i = 0; i < 3; ++i)
      s.an[i][n_in] = static_cast<float>(std::fabs(Fma(h.R[2][i], nz, Fma(h.R[1][i], ny, h.R[0][i] * nx))));
    const double u0 = (x - h.box.bottom) / h.box.depth;
    const double u1 = (y - h.box.ylo) / h.box.outer;
    const double u2 = (z + h.box.height) / h.box.double_height;
    s.u[0][n_in] = u0;
    s.u[1][n_in] = u1;
    s.u[2][n_in] = u2;
    s.cell[0][n_in] = static_cast<uint8_t>(Cell(u0));
    s.cell[1][n_in] = static_cast<uint8_t>(Cell(u1));
    s.cell[2][n_in] = static_cast<uint8_t>(Cell(u2));
    ++n_in;
  }

  // 3. Shadow into the three views' running means.
  const ShadowConfig& sc = cfg.shadow;
  if (sc.mode == ShadowMode::kGiven) {
    const auto& sp = in.shadow_points;
    const uint32_t j = pose.sample_index;
    for (uint32_t k = sp.offsets[j]; k < sp.offsets[j + 1]; ++k)
      ShadowPoint(s, h, sp.xyz[3 * k], sp.xyz[3 * k + 1], sp.xyz[3 * k + 2]);
  } else if (sc.mode == ShadowMode::kGenerate && region != nullptr) {
    const double reach = cfg.shadow.jitter_clamp * sc.jitter_sigma_m * 1.7320508075688772 * (1 + 1e-6) + 1e-9;
    const double blo = h.box.bottom - reach, bhi = h.box.top + reach;
    const double ylo = h.box.ylo - reach, yhi = h.box.yhi + reach;
    const double zlo = h.box.zlo - reach, zhi = h.box.zhi + reach;
    const int ny = region->hi[1] - region->lo[1] + 1;
    const int words = (region->hi[2] - region->lo[2] + 1 + 63) / 64;
    const double voxel = sc.voxel_m;
    for (int ix = hand_box->lo[0]; ix <= hand_box->hi[0]; ++ix) {
      const double cx = static_cast<double>(ix) * voxel;
      for (int iy = hand_box->lo[1]; iy <= hand_box->hi[1]; ++iy) {
        const double cy = static_cast<double>(iy) * voxel;
        const uint64_t* row = s.bitmap.data() +
                              (static_cast<std::size_t>(ix - region->lo[0]) * ny + (iy - region->lo[1])) * words;
        const int zb = hand_box->lo[2] - region->lo[2], ze = hand_box->hi[2] - region->lo[2];
        for (int w = zb >> 6; w <= (ze >> 6); ++w) {
          uint64_t bits = row[w];
          if (w == (zb >> 6)) bits &= ~uint64_t{0} << (zb & 63);
          if (w == (ze >> 6) && (ze & 63) != 63) bits &= (uint64_t{1} << ((ze & 63) + 1)) - 1;
          while (bits) {
            const int iz = region->lo[2] + w * 64 + __builtin_ctzll(bits);
            bits &= bits - 1;
            const double cz = static_cast<double>(iz) * voxel;
            // Conservative: the corner must lie within the jitter reach of the box.
            const double d0 = cx - s0, d1 = cy - s1, d2 = cz - s2;
            const double x = h.R[0][0] * d0 + h.R[1][0] * d1 + h.R[2][0] * d2;
            if (!(x > blo && x < bhi)) continue;
            const double y = h.R[0][1] * d0 + h.R[1][1] * d1 + h.R[2][1] * d2;
            if (!(y > ylo && y < yhi)) continue;
            const double z = h.R[0][2] * d0 + h.R[1][2] * d1 + h.R[2][2] * d2;
            if (!(z > zlo && z < zhi)) continue;
            const double off = ZigguratNormal(*jitter, VoxelKey(ix, iy, iz), sc.jitter_clamp) * sc.jitter_sigma_m;
            ShadowPoint(s, h, cx + off, cy + off, cz + off);
          }
        }
      }
    }
  }

  // 4. Per view: neighbour cell state, then dilation, normalisation, bytes.
  static constexpr int kPerm[3][3] = {{0, 1, 2}, {2, 1, 0}, {2, 0, 1}};
  float* nst = s.nstate.data();
  float* dcnt = s.dcount.data();
  float* davg = s.davg.data();
  for (int view = 0; view < 3; ++view) {
    const uint8_t* cr = s.cell[kPerm[view][0]].data();
    const uint8_t* cc = s.cell[kPerm[view][1]].data();
    const double* zz = s.u[kPerm[view][2]].data();
    for (std::size_t i = 0; i < n_in; ++i) {
      const int pix = (kSize - 1 - cr[i]) * kSize + cc[i];
      float* v = nst + 3 * pix;
      const float n0 = s.an[0][i], n1 = s.an[1][i], n2 = s.an[2][i];
      if (v[0] == 0 && v[1] == 0 && v[2] == 0) {
        v[0] = n0;
        v[1] = n1;
        v[2] = n2;
      } else {
        const float ss = Fmaf(v[2], v[2], Fmaf(v[1], v[1], v[0] * v[0]));
        const double inv = 1.0 / static_cast<double>(__builtin_sqrtf(ss));
        v[0] = v[0] + static_cast<float>(static_cast<double>(n0 - v[0]) * inv);
        v[1] = v[1] + static_cast<float>(static_cast<double>(n1 - v[1]) * inv);
        v[2] = v[2] + static_cast<float>(static_cast<double>(n2 - v[2]) * inv);
      }
      dcnt[pix] = static_cast<float>(static_cast<double>(dcnt[pix]) + 1.0);
      const double a = davg[pix];
      davg[pix] = static_cast<float>(Fma(zz[i] - a, 1.0 / static_cast<double>(dcnt[pix]), a));
    }
    // Planes from the state; the state is zeroed on the way for the next view / hand.
    float* P = s.planes.data();
    float* scnt = s.scount.data() + view * kPlane;
    float* savg = s.savg.data() + view * kPlane;
    float mx = -INFINITY;
    for (int i = 0; i < kPlane; ++i)
      if (scnt[i] > 0) mx = std::max(mx, savg[i]);
    for (int i = 0; i < kPlane; ++i) {
      P[i] = nst[3 * i];
      P[kPlane + i] = nst[3 * i + 1];
      P[2 * kPlane + i] = nst[3 * i + 2];
      P[3 * kPlane + i] = dcnt[i] > 0 ? static_cast<float>(1.0 - static_cast<double>(davg[i])) : 0.0f;
      P[4 * kPlane + i] = scnt[i] > 0 ? mx - savg[i] : 0.0f;
    }
    std::memset(nst, 0, sizeof(float) * 3 * kPlane);
    std::memset(dcnt, 0, sizeof(float) * kPlane);
    std::memset(davg, 0, sizeof(float) * kPlane);
    std::memset(scnt, 0, sizeof(float) * kPlane);
    std::memset(savg, 0, sizeof(float) * kPlane);
    for (int c = 0; c < 5; ++c) Dilate(P + c * kPlane, s.tmp.data());
    uint8_t* o = img + static_cast<std::size_t>(5 * view) * kPlane;
    Normalize(P, 3, /*rtype_is_32f=*/false, o);
    Normalize(P + 3 * kPlane, 1, true, o + 3 * kPlane);
    Normalize(P + 4 * kPlane, 1, true, o + 4 * kPlane);
  }
}

// Sets the bitmap bits of every draw of every neighbour that can land in `region`.
void BuildShadowBitmap(const ShadowConfig& sc, EncoderWorkspace::Impl::Slot& s, std::size_t n_nn,
                       const Vec3& vec, const IBox& region, uint32_t sample) {
  const int nx = region.hi[0] - region.lo[0] + 1, ny = region.hi[1] - region.lo[1] + 1;
  const int nzv = region.hi[2] - region.lo[2] + 1;
  const int words = (nzv + 63) / 64;
  std::memset(s.bitmap.data(), 0, sizeof(uint64_t) * static_cast<std::size_t>(nx) * ny * words);
  const double inv_voxel = 1.0 / sc.voxel_m;
  const DrawStream draws(sc.seed, sample);
  const int wpp = WordsPerPoint(sc.steps);
  const double v[3] = {vec.x(), vec.y(), vec.z()};
  for (std::size_t k = 0; k < n_nn; ++k) {
    const double p[3] = {s.px[k], s.py[k], s.pz[k]};
    bool hit = true;
    for (int w = 0; w < 3 && hit; ++w) {
      const int a = VoxelOf(p[w], 0.0, v[w], inv_voxel), b = VoxelOf(p[w], 1.0, v[w], inv_voxel);
      hit = std::max(a, b) >= region.lo[w] && std::min(a, b) <= region.hi[w];
    }
    if (!hit) continue;
    for (int t0 = 0; t0 < sc.steps; t0 += 4) {
      const uint64_t word = draws.Bits(k * static_cast<uint64_t>(wpp) + t0 / 4);
      const int tn = std::min(4, sc.steps - t0);
      for (int m = 0; m < tn; ++m) {
        const double r = static_cast<double>((word >> (16 * m)) & 0x7FFF) * kRandScale;
        const int ix = VoxelOf(p[0], r, v[0], inv_voxel) - region.lo[0];
        const int iy = VoxelOf(p[1], r, v[1], inv_voxel) - region.lo[1];
        const int iz = VoxelOf(p[2], r, v[2], inv_voxel) - region.lo[2];
        if (static_cast<unsigned>(ix) >= static_cast<unsigned>(nx) ||
            static_cast<unsigned>(iy) >= static_cast<unsigned>(ny) ||
            static_cast<unsigned>(iz) >= static_cast<unsigned>(nzv))
          continue;
        s.bitmap[(static_cast<std::size_t>(ix) * ny + iy) * words + (iz >> 6)] |= uint64_t{1} << (iz & 63);
      }
    }
  }
}

void EncodeGroup(const EncoderInputs& in, std::span<const HandPose> poses, const uint32_t* members,
                 std::size_t n_members, const ImageEncoderConfig& cfg, EncoderWorkspace::Impl& ws,
                 EncoderWorkspace::Impl::Slot& s, ImageBatch& out) {
  const uint32_t j = poses[members[0]].sample_index;
  const uint32_t* nn = in.neighbours.indices.data() + in.neighbours.offsets[j];
  const std::size_t n_nn = in.neighbours.offsets[j + 1] - in.neighbours.offsets[j];
  for (std::size_t k = 0; k < n_nn; ++k) {  // gather once per sample
    const uint32_t q = nn[k];
    s.px[k] = in.cloud.x[q];
    s.py[k] = in.cloud.y[q];
    s.pz[k] = in.cloud.z[q];
    s.nx[k] = in.cloud.nx[q];
    s.ny[k] = in.cloud.ny[q];
    s.nz[k] = in.cloud.nz[q];
  }
  const ShadowConfig& sc = cfg.shadow;
  const bool generate = sc.mode == ShadowMode::kGenerate && n_nn > 0;
  Vec3 vec = Vec3::Zero();
  IBox region{};
  bool shared_region = false;
  const DrawStream jitter(sc.seed, kJitterStream | j);
  if (generate) {
    vec = ShadowVector(in.cloud, nn, n_nn, in.viewpoint, sc.length_m);
    for (std::size_t m = 0; m < n_members; ++m) {
      const IBox b = HandVoxelBox(poses[members[m]], cfg.geometry, ws.jitter_reach_m, sc.voxel_m);
      for (int w = 0; w < 3; ++w) {
        region.lo[w] = m == 0 ? b.lo[w] : std::min(region.lo[w], b.lo[w]);
        region.hi[w] = m == 0 ? b.hi[w] : std::max(region.hi[w], b.hi[w]);
      }
    }
    shared_region = true;
    for (int w = 0; w < 3; ++w) shared_region &= region.hi[w] - region.lo[w] + 1 <= ws.bitmap_axis;
    if (shared_region) BuildShadowBitmap(sc, s, n_nn, vec, region, j);
  }
  for (std::size_t m = 0; m < n_members; ++m) {
    const uint32_t i = members[m];
    const HandPose& pose = poses[i];
    IBox hb{};
    const IBox* reg = nullptr;
    if (generate) {
      hb = HandVoxelBox(pose, cfg.geometry, ws.jitter_reach_m, sc.voxel_m);
      if (!shared_region) {  // hands of this sample spread too far: one region per hand
        BuildShadowBitmap(sc, s, n_nn, vec, hb, j);
        region = hb;
      }
      reg = &region;
    }
    EncodeHand(in, pose, cfg, s, n_nn, reg, &hb, &jitter, out.image(i));
  }
}

}  // namespace

int HandRegionAxis(const ImageGeometry& g, const ShadowConfig& s) {
  const double reach = s.jitter_clamp * s.jitter_sigma_m * 1.7320508075688772 * (1 + 1e-6) + 1e-9;
  const double hx = g.depth_m / 2 + reach, hy = g.outer_diameter_m / 2 + reach, hz = g.half_height_m + reach;
  const double e = std::sqrt(hx * hx + hy * hy + hz * hz) + 1e-9;
  return static_cast<int>(std::ceil(2 * e / s.voxel_m)) + 4;
}

bool CpuHasFma() {
#if defined(TONGS_ENC_X86)
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
#else
  return true;
#endif
}

void EncodeFast(const EncoderInputs& in, std::span<const HandPose> poses,
                const ImageEncoderConfig& cfg, EncoderWorkspace::Impl& ws, const Executor& exec,
                ImageBatch& out) {
  const std::size_t n_samples = in.neighbours.offsets.size() - 1;
  ws.ReserveCandidates(poses.size(), n_samples);
  // Group valid candidates by sample (ordered counting sort); invalid ones get zero images.
  uint32_t* cnt = ws.sample_count.data();
  std::fill(cnt, cnt + n_samples, 0u);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (poses[i].valid) {
      ++cnt[poses[i].sample_index];
    } else {
      std::memset(out.image(i), 0, ImageBatch::kBytes);
    }
  }
  std::size_t groups = 0, total = 0;
  for (std::size_t j = 0; j < n_samples; ++j) {
    if (cnt[j] == 0) continue;
    TONGS_CHECK(in.neighbours.offsets[j + 1] - in.neighbours.offsets[j] <=
                    static_cast<uint32_t>(ws.max_neighbours),
                "encoder: sample ", j, " has ", in.neighbours.offsets[j + 1] - in.neighbours.offsets[j],
                " neighbours > max_neighbours ", ws.max_neighbours);
    ws.group_sample[groups] = static_cast<uint32_t>(j);
    ws.group_offsets[groups] = static_cast<uint32_t>(total);
    const uint32_t c = cnt[j];
    cnt[j] = static_cast<uint32_t>(total);  // becomes the write cursor
    total += c;
    ++groups;
  }
  ws.group_offsets[groups] = static_cast<uint32_t>(total);
  for (std::size_t i = 0; i < poses.size(); ++i)
    if (poses[i].valid) ws.members[cnt[poses[i].sample_index]++] = static_cast<uint32_t>(i);

  auto body = [&](std::size_t b, std::size_t e) {
    const int slot = ws.Acquire();
    for (std::size_t g = b; g < e; ++g)
      EncodeGroup(in, poses, ws.members.data() + ws.group_offsets[g],
                  ws.group_offsets[g + 1] - ws.group_offsets[g], cfg, ws, ws.slots[slot], out);
    ws.Release(slot);
  };
  exec.ForEach(groups, 1, body);
}

}  // namespace tongs::encoder_detail

#if defined(TONGS_ENC_X86)
#pragma GCC pop_options
#endif

// ------------------------------------------------------------------------------------------
// Workspace (plain code, outside the target region).
// ------------------------------------------------------------------------------------------
namespace tongs {

void EncoderWorkspace::Impl::Reserve(const ImageEncoderConfig& config, int n_slots) {
  using encoder_detail::kPlane;
  max_neighbours = config.max_neighbours;
  bitmap_axis = 2 * encoder_detail::HandRegionAxis(config.geometry, config.shadow);
  bitmap_words = (bitmap_axis + 63) / 64;
  voxel_m = config.shadow.voxel_m;
  geometry = config.geometry;
  jitter_reach_m = config.shadow.jitter_clamp * config.shadow.jitter_sigma_m * 1.7320508075688772 * (1 + 1e-6) + 1e-9;
  slots.resize(static_cast<std::size_t>(n_slots));
  const std::size_t nn = PadToBlock(static_cast<std::size_t>(max_neighbours));
  for (Slot& s : slots) {
    for (auto* v : {&s.px, &s.py, &s.pz, &s.nx, &s.ny, &s.nz, &s.h0, &s.h1, &s.h2, &s.u[0], &s.u[1], &s.u[2]})
      v->assign(nn, 0.0);
    for (auto& c : s.cell) c.assign(nn, 0);
    for (auto& a : s.an) a.assign(nn, 0.0f);
    s.nstate.assign(3 * kPlane, 0.0f);
    s.dcount.assign(kPlane, 0.0f);
    s.davg.assign(kPlane, 0.0f);
    s.scount.assign(3 * kPlane, 0.0f);
    s.savg.assign(3 * kPlane, 0.0f);
    s.planes.assign(5 * kPlane, 0.0f);
    s.tmp.assign(kPlane, 0.0f);
    s.bitmap.assign(static_cast<std::size_t>(bitmap_axis) * bitmap_axis * bitmap_words, 0);
  }
  free_mask.store(n_slots == 64 ? ~uint64_t{0} : (uint64_t{1} << n_slots) - 1);
}

void EncoderWorkspace::Impl::ReserveCandidates(std::size_t candidates, std::size_t samples) {
  if (members.size() < candidates) members.resize(candidates);
  if (sample_count.size() < samples) sample_count.resize(samples);
  if (group_offsets.size() < samples + 1) group_offsets.resize(samples + 1);
  if (group_sample.size() < samples) group_sample.resize(samples);
}

bool EncoderWorkspace::Impl::Fits(const ImageEncoderConfig& config) const {
  return config.max_neighbours <= max_neighbours && config.shadow.voxel_m == voxel_m &&
         2 * encoder_detail::HandRegionAxis(config.geometry, config.shadow) <= bitmap_axis;
}

int EncoderWorkspace::Impl::Acquire() {
  uint64_t m = free_mask.load(std::memory_order_acquire);
  for (;;) {
    if (m == 0) {  // more concurrent tasks than slots: cannot happen when slots >= threads
      m = free_mask.load(std::memory_order_acquire);
      continue;
    }
    const int b = __builtin_ctzll(m);
    if (free_mask.compare_exchange_weak(m, m & ~(uint64_t{1} << b), std::memory_order_acq_rel))
      return b;
  }
}

void EncoderWorkspace::Impl::Release(int slot) {
  free_mask.fetch_or(uint64_t{1} << slot, std::memory_order_release);
}

}  // namespace tongs
