// Image encoder: configuration, workspace, the plain serial reference, and the entry points.
// The fast path lives in image_encoder_fast.cc. GPD SPEC (c) is the source of every formula.
#include "kernels/image_encoder.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <set>
#include <vector>

#include "geometry/error.h"
#include "kernels/image_encoder_internal.h"
#include "kernels/image_encoder_workspace.h"

#if defined(__GNUC__) && !defined(__clang__)
// Every rounding below is written out; GCC must not fuse a*b+c behind our back (GCC 12
// contracts by default even with -std=c++20). Explicit FMAs are std::fma.
#pragma GCC optimize("fp-contract=off")
#endif

namespace tongs {

void ImageGeometry::Validate(std::string_view prefix) const {
  TONGS_CHECK(depth_m > 0 && std::isfinite(depth_m), prefix, "depth_m must be > 0, got ", depth_m);
  TONGS_CHECK(outer_diameter_m > 0 && std::isfinite(outer_diameter_m), prefix,
              "outer_diameter_m must be > 0, got ", outer_diameter_m);
  TONGS_CHECK(half_height_m > 0 && std::isfinite(half_height_m), prefix,
              "half_height_m must be > 0, got ", half_height_m);
}

void ShadowConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(length_m > 0 && length_m < 10, prefix, "length_m must be in (0, 10), got ", length_m);
  TONGS_CHECK(voxel_m > 1e-5 && voxel_m < 1, prefix, "voxel_m must be in (1e-5, 1), got ", voxel_m);
  TONGS_CHECK(steps >= 1 && steps <= 4096, prefix, "steps must be in [1, 4096], got ", steps);
  TONGS_CHECK(jitter_sigma_m >= 0 && jitter_sigma_m < 1, prefix,
              "jitter_sigma_m must be in [0, 1), got ", jitter_sigma_m);
  TONGS_CHECK(jitter_clamp > 0 && jitter_clamp <= 8.5, prefix,
              "jitter_clamp must be in (0, 8.5], got ", jitter_clamp);
}

namespace {
// "<prefix><name>" in a stack buffer: validation runs on every call and must not allocate.
struct Prefix {
  char buf[160];
  std::size_t n = 0;
  Prefix(std::string_view a, std::string_view b) {
    for (std::string_view p : {a, b})
      for (char c : p)
        if (n + 1 < sizeof(buf)) buf[n++] = c;
    buf[n] = '\0';
  }
  operator std::string_view() const { return {buf, n}; }  // NOLINT: implicit by design
};
}  // namespace

void ImageEncoderConfig::Validate(std::string_view prefix) const {
  geometry.Validate(Prefix(prefix, "geometry."));
  shadow.Validate(Prefix(prefix, "shadow."));
  TONGS_CHECK(max_neighbours >= 1, prefix, "max_neighbours must be >= 1, got ", max_neighbours);
}

HandPose HandPoseFromBatch(const CandidateBatch& batch, std::size_t i) {
  HandPose p;
  p.R = batch.rotation(i);
  p.sample = batch.sample(i);
  p.bottom_m = batch.bottom_m[i];
  p.center_m = batch.center_m[i];
  p.sample_index = batch.sample_index[i];
  p.valid = batch.valid(i);
  return p;
}

namespace encoder_detail {

ZigTables::ZigTables() {
  const double f = std::exp(-0.5 * kR * kR);
  x[0] = kV / f;
  x[1] = kR;
  for (int i = 2; i < kN; ++i) x[i] = std::sqrt(-2.0 * std::log(kV / x[i - 1] + std::exp(-0.5 * x[i - 1] * x[i - 1])));
  x[kN] = 0.0;
  for (int i = 0; i < kN; ++i) ratio[i] = x[i + 1] / x[i];
}
const ZigTables& ZigTablesInstance() {
  static const ZigTables t;
  return t;
}

namespace {
inline double Unit53(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }
}  // namespace

double ZigguratNormal(const DrawStream& stream, uint64_t key, double clamp) {
  const ZigTables& z = ZigTablesInstance();
  double result = 0.0;
  for (uint64_t attempt = 0; attempt < 8; ++attempt) {
    const uint64_t bits = stream.Bits(key * 8 + attempt);
    const int layer = static_cast<int>(bits & 127);
    const double u = 2.0 * Unit53(bits) - 1.0;  // bits 11..63, independent of the layer bits
    const double xv = u * z.x[layer];
    if (std::fabs(u) < z.ratio[layer]) {
      result = xv;
      break;
    }
    const uint64_t b2 = stream.Bits((key * 8 + attempt) ^ (uint64_t{1} << 62));
    if (layer == 0) {  // tail beyond R (Marsaglia 1964)
      const uint64_t b3 = stream.Bits((key * 8 + attempt) ^ (uint64_t{3} << 61));
      const double a = -std::log(1.0 - Unit53(b2)) / ZigTables::kR;
      const double b = -std::log(1.0 - Unit53(b3));
      if (b + b >= a * a) {
        result = u < 0 ? -(ZigTables::kR + a) : ZigTables::kR + a;
        break;
      }
      continue;
    }
    const double f0 = std::exp(-0.5 * z.x[layer] * z.x[layer]);
    const double f1 = std::exp(-0.5 * z.x[layer + 1] * z.x[layer + 1]);
    if (f0 + Unit53(b2) * (f1 - f0) < std::exp(-0.5 * xv * xv)) {
      result = xv;
      break;
    }
  }
  return std::clamp(result, -clamp, clamp);
}

}  // namespace encoder_detail

// ------------------------------------------------------------------------------------------
// Reference: GPD's steps as SPEC (c) lists them, one hand at a time, no shortcuts.
// ------------------------------------------------------------------------------------------
namespace {

using encoder_detail::kPlane;
using encoder_detail::kSize;

struct UnitPoint {
  double u[3];
};

// Hand-frame coordinates R^T (p - s): Eigen's coefficient product for 3-deep dot products,
// which GPD's -mfma build evaluates as fma(c2, d2, fma(c1, d1, c0 * d0)).
Vec3 ToHandRef(const Mat3& R, const Vec3& d) {
  Vec3 h;
  for (int i = 0; i < 3; ++i) h[i] = std::fma(R(2, i), d[2], std::fma(R(1, i), d[1], R(0, i) * d[0]));
  return h;
}

bool InBoxRef(const Vec3& h, const HandPose& pose, const ImageGeometry& g) {
  const double half_outer = g.outer_diameter_m / 2.0;
  return h[0] > pose.bottom_m && h[0] < pose.bottom_m + g.depth_m &&
         h[1] > pose.center_m - half_outer && h[1] < pose.center_m + half_outer &&
         h[2] > -1.0 * g.half_height_m && h[2] < g.half_height_m;
}

UnitPoint ToUnitRef(const Vec3& h, const HandPose& pose, const ImageGeometry& g) {
  const double half_outer = g.outer_diameter_m / 2.0;
  const double double_height = 2.0 * g.half_height_m;
  return {{(h[0] - pose.bottom_m) / g.depth_m,
           (h[1] - (pose.center_m - half_outer)) / g.outer_diameter_m,
           (h[2] + g.half_height_m) / double_height}};
}

int CellRef(double u) {
  const double cellsize = 1.0 / static_cast<double>(kSize);
  return std::min(static_cast<int>(std::floor(u / cellsize)), kSize - 1);
}

// 3x3 grey dilation, pixels outside the image ignored (OpenCV's default border for dilate).
void DilateRef(const float* in, float* out) {
  for (int r = 0; r < kSize; ++r)
    for (int c = 0; c < kSize; ++c) {
      float m = -INFINITY;
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if (rr >= 0 && rr < kSize && cc >= 0 && cc < kSize) m = std::max(m, in[rr * kSize + cc]);
        }
      out[r * kSize + c] = m;
    }
}

uint8_t ToByteRef(float v) {
  const float s = v * 255.0f;             // convertTo(CV_8U, 255): one float rounding
  const float r = std::nearbyint(s);      // cvRound: round half to even
  return static_cast<uint8_t>(std::clamp(r, 0.0f, 255.0f));
}

// cv::normalize(NORM_MINMAX, 0..1) over `nch` planes jointly, then convertTo(CV_8U, 255).
// rtype_is_32f: the CV_32F branch of normalize (float scale and shift) vs the CV_32FC3 one.
void NormalizeRef(const float* const* planes, int nch, bool rtype_is_32f, uint8_t* const* out) {
  double smin = INFINITY, smax = -INFINITY;
  for (int c = 0; c < nch; ++c)
    for (int i = 0; i < kPlane; ++i) {
      smin = std::min(smin, static_cast<double>(planes[c][i]));
      smax = std::max(smax, static_cast<double>(planes[c][i]));
    }
  double scale = 1.0 * (smax - smin > 2.220446049250313e-16 ? 1.0 / (smax - smin) : 0.0);
  double shift;
  if (rtype_is_32f) {
    scale = static_cast<float>(scale);
    shift = static_cast<double>(0.0f) - static_cast<double>(static_cast<float>(smin * scale));
  } else {
    shift = 0.0 - smin * scale;
  }
  const float a = static_cast<float>(scale), b = static_cast<float>(shift);
  for (int c = 0; c < nch; ++c)
    for (int i = 0; i < kPlane; ++i) out[c][i] = ToByteRef(std::fma(planes[c][i], a, b));
}

void EncodeOneReference(const EncoderInputs& in, const HandPose& pose,
                        const ImageEncoderConfig& cfg, uint8_t* img) {
  std::memset(img, 0, ImageBatch::kBytes);
  if (!pose.valid) return;
  const ImageGeometry& g = cfg.geometry;
  const uint32_t j = pose.sample_index;
  const uint32_t* nn = in.neighbours.indices.data() + in.neighbours.offsets[j];
  const std::size_t n_nn = in.neighbours.offsets[j + 1] - in.neighbours.offsets[j];

  // 1-3. Neighbours to the hand frame, box crop, unit coordinates (neighbour order).
  std::vector<UnitPoint> pts;
  std::vector<std::array<float, 3>> nrm;
  for (std::size_t k = 0; k < n_nn; ++k) {
    const uint32_t q = nn[k];
    const Vec3 d(static_cast<double>(in.cloud.x[q]) - pose.sample[0],
                 static_cast<double>(in.cloud.y[q]) - pose.sample[1],
                 static_cast<double>(in.cloud.z[q]) - pose.sample[2]);
    const Vec3 h = ToHandRef(pose.R, d);
    if (!InBoxRef(h, pose, g)) continue;
    const Vec3 nh = ToHandRef(pose.R, Vec3(in.cloud.nx[q], in.cloud.ny[q], in.cloud.nz[q]));
    pts.push_back(ToUnitRef(h, pose, g));
    nrm.push_back({static_cast<float>(std::fabs(nh[0])), static_cast<float>(std::fabs(nh[1])),
                   static_cast<float>(std::fabs(nh[2]))});
  }

  // 4. Shadow points in unit coordinates.
  std::vector<UnitPoint> shadow;
  auto add_shadow = [&](const Vec3& p) {
    const Vec3 h = ToHandRef(pose.R, p - pose.sample);
    if (InBoxRef(h, pose, g)) shadow.push_back(ToUnitRef(h, pose, g));
  };
  if (cfg.shadow.mode == ShadowMode::kGiven) {
    const auto& sp = in.shadow_points;
    for (uint32_t k = sp.offsets[j]; k < sp.offsets[j + 1]; ++k)
      add_shadow(Vec3(sp.xyz[3 * k], sp.xyz[3 * k + 1], sp.xyz[3 * k + 2]));
  } else if (cfg.shadow.mode == ShadowMode::kGenerate && n_nn > 0) {
    const ShadowConfig& sc = cfg.shadow;
    const Vec3 vec = encoder_detail::ShadowVector(in.cloud, nn, n_nn, in.viewpoint, sc.length_m);
    const double inv_voxel = 1.0 / sc.voxel_m;
    const encoder_detail::DrawStream draws(sc.seed, j);
    const int words = encoder_detail::WordsPerPoint(sc.steps);
    std::set<std::array<int, 3>> voxels;  // GPD: unordered hash set; here sorted (lexicographic)
    for (std::size_t k = 0; k < n_nn; ++k) {
      const double px = in.cloud.x[nn[k]], py = in.cloud.y[nn[k]], pz = in.cloud.z[nn[k]];
      for (int t = 0; t < sc.steps; ++t) {
        const uint64_t word = draws.Bits(k * static_cast<uint64_t>(words) + t / 4);
        const double r = static_cast<double>((word >> (16 * (t % 4))) & 0x7FFF) * encoder_detail::kRandScale;
        voxels.insert({encoder_detail::VoxelOf(px, r, vec.x(), inv_voxel),
                       encoder_detail::VoxelOf(py, r, vec.y(), inv_voxel),
                       encoder_detail::VoxelOf(pz, r, vec.z(), inv_voxel)});
      }
    }
    const encoder_detail::DrawStream jitter(sc.seed, encoder_detail::kJitterStream | j);
    for (const auto& v : voxels) {
      const double gn = encoder_detail::ZigguratNormal(jitter, encoder_detail::VoxelKey(v[0], v[1], v[2]),
                                                       sc.jitter_clamp);
      const double off = gn * sc.jitter_sigma_m;
      add_shadow(Vec3(static_cast<double>(v[0]) * sc.voxel_m + off,
                      static_cast<double>(v[1]) * sc.voxel_m + off,
                      static_cast<double>(v[2]) * sc.voxel_m + off));
    }
  }

  // 5-7. Three views by cumulative row swaps: (u0,u1,u2), (u2,u1,u0), (u2,u0,u1).
  static constexpr int kPerm[3][3] = {{0, 1, 2}, {2, 1, 0}, {2, 0, 1}};
  for (int view = 0; view < 3; ++view) {
    const int* P = kPerm[view];
    std::vector<float> nimg(3 * kPlane, 0.0f), dimg(kPlane, 0.0f), avgs(kPlane, 0.0f),
        counts(kPlane, 0.0f);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const int vi = CellRef(pts[i].u[P[0]]), hi = CellRef(pts[i].u[P[1]]);
      const int idx = hi + vi * kSize;
      const int pix = (kSize - 1 - vi) * kSize + hi;
      // Normals: first point sets, later points v += (|n| - v) / ||v|| (GPD's quirk).
      float* v = &nimg[3 * pix];
      if (v[0] == 0 && v[1] == 0 && v[2] == 0) {
        v[0] = nrm[i][0];
        v[1] = nrm[i][1];
        v[2] = nrm[i][2];
      } else {
        const float ss = std::fma(v[2], v[2], std::fma(v[1], v[1], v[0] * v[0]));
        const double inv = 1.0 / static_cast<double>(std::sqrt(ss));
        for (int c = 0; c < 3; ++c) {
          const float diff = nrm[i][c] - v[c];
          v[c] = v[c] + static_cast<float>(static_cast<double>(diff) * inv);
        }
      }
      // Depth: running mean in double stored as float; pixel = 1 - mean.
      counts[idx] = static_cast<float>(static_cast<double>(counts[idx]) + 1.0);
      const double z = pts[i].u[P[2]], a = avgs[idx];
      avgs[idx] = static_cast<float>(std::fma(z - a, 1.0 / static_cast<double>(counts[idx]), a));
      dimg[pix] = static_cast<float>(1.0 - static_cast<double>(avgs[idx]));
    }
    std::vector<float> simg(kPlane, 0.0f), scounts(kPlane, 0.0f);
    std::vector<uint8_t> occupied(kPlane, 0);
    for (const UnitPoint& sp : shadow) {
      const int vi = CellRef(sp.u[P[0]]), hi = CellRef(sp.u[P[1]]);
      const int idx = hi + vi * kSize;
      const int pix = (kSize - 1 - vi) * kSize + hi;
      scounts[idx] = static_cast<float>(static_cast<double>(scounts[idx]) + 1.0);
      const double z = sp.u[P[2]], a = simg[pix];
      simg[pix] = static_cast<float>(std::fma(z - a, 1.0 / static_cast<double>(scounts[idx]), a));
      occupied[pix] = 1;
    }
    float mx = 0.0f;  // minMaxLoc over occupied cells (0 when none)
    bool any = false;
    for (int i = 0; i < kPlane; ++i)
      if (occupied[i]) {
        mx = any ? std::max(mx, simg[i]) : simg[i];
        any = true;
      }
    for (int i = 0; i < kPlane; ++i) simg[i] = (occupied[i] ? mx : 0.0f) - simg[i];

    // Split the normals image into planes, dilate each channel, normalise, convert.
    std::vector<float> planes(5 * kPlane), dil(5 * kPlane);
    for (int i = 0; i < kPlane; ++i)
      for (int c = 0; c < 3; ++c) planes[c * kPlane + i] = nimg[3 * i + c];
    std::copy(dimg.begin(), dimg.end(), planes.begin() + 3 * kPlane);
    std::copy(simg.begin(), simg.end(), planes.begin() + 4 * kPlane);
    for (int c = 0; c < 5; ++c) DilateRef(&planes[c * kPlane], &dil[c * kPlane]);
    uint8_t* outp[5];
    const float* inp[5];
    for (int c = 0; c < 5; ++c) {
      outp[c] = img + static_cast<std::size_t>(5 * view + c) * kPlane;
      inp[c] = &dil[c * kPlane];
    }
    NormalizeRef(inp, 3, /*rtype_is_32f=*/false, outp);
    NormalizeRef(inp + 3, 1, true, outp + 3);
    NormalizeRef(inp + 4, 1, true, outp + 4);
  }
}

void CheckInputs(const EncoderInputs& in, std::size_t n_poses, const ImageEncoderConfig& cfg,
                 const ImageBatch& out) {
  cfg.Validate("encoder.");
  TONGS_CHECK(in.cloud.x && in.cloud.y && in.cloud.z, "encoder: cloud has no points");
  TONGS_CHECK(in.cloud.nx && in.cloud.ny && in.cloud.nz, "encoder: cloud has no normals");
  TONGS_CHECK(!in.neighbours.offsets.empty(), "encoder: neighbour offsets are empty");
  TONGS_CHECK(out.capacity() >= n_poses, "encoder: image batch capacity ", out.capacity(),
              " < candidates ", n_poses);
  const auto& off = in.neighbours.offsets;
  for (std::size_t j = 0; j + 1 < off.size(); ++j)
    TONGS_CHECK(off[j] <= off[j + 1], "encoder: neighbour offsets decrease at sample ", j);
  TONGS_CHECK(off.back() <= in.neighbours.indices.size(), "encoder: neighbour offsets end at ",
              off.back(), " > indices ", in.neighbours.indices.size());
  for (uint32_t q : in.neighbours.indices)
    TONGS_CHECK(q < in.cloud.n, "encoder: neighbour index ", q, " >= cloud size ", in.cloud.n);
  if (cfg.shadow.mode == ShadowMode::kGiven) {
    const auto& so = in.shadow_points.offsets;
    TONGS_CHECK(so.size() >= off.size(), "encoder: shadow offsets cover ", so.size(),
                " entries < neighbour offsets ", off.size());
    for (std::size_t j = 0; j + 1 < so.size(); ++j)
      TONGS_CHECK(so[j] <= so[j + 1], "encoder: shadow offsets decrease at sample ", j);
    TONGS_CHECK(3 * static_cast<std::size_t>(so.back()) <= in.shadow_points.xyz.size(),
                "encoder: shadow offsets end past the xyz array");
  }
}

void CheckPoses(std::span<const HandPose> poses, const EncoderInputs& in) {
  const std::size_t n_samples = in.neighbours.offsets.size() - 1;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (!poses[i].valid) continue;
    TONGS_CHECK(poses[i].sample_index < n_samples, "encoder: candidate ", i, " sample_index ",
                poses[i].sample_index, " >= samples ", n_samples);
    TONGS_CHECK(poses[i].R.allFinite() && poses[i].sample.allFinite() &&
                    std::isfinite(poses[i].bottom_m) && std::isfinite(poses[i].center_m),
                "encoder: candidate ", i, " has a non-finite pose");
  }
}

}  // namespace

void EncodeImagesReference(const EncoderInputs& in, std::span<const HandPose> poses,
                           const ImageEncoderConfig& config, ImageBatch& out) {
  CheckInputs(in, poses.size(), config, out);
  CheckPoses(poses, in);
  for (std::size_t i = 0; i < poses.size(); ++i) EncodeOneReference(in, poses[i], config, out.image(i));
  out.size = poses.size();
}

// ------------------------------------------------------------------------------------------
// Entry points of the fast path.
// ------------------------------------------------------------------------------------------
EncoderWorkspace::~EncoderWorkspace() { delete impl_; }
EncoderWorkspace::EncoderWorkspace(EncoderWorkspace&& o) noexcept : impl_(o.impl_), slots_(o.slots_) {
  o.impl_ = nullptr;
  o.slots_ = 0;
}
EncoderWorkspace& EncoderWorkspace::operator=(EncoderWorkspace&& o) noexcept {
  if (this != &o) {
    delete impl_;
    impl_ = o.impl_;
    slots_ = o.slots_;
    o.impl_ = nullptr;
    o.slots_ = 0;
  }
  return *this;
}

void EncoderWorkspace::Reserve(const ImageEncoderConfig& config, int slots) {
  config.Validate("encoder.");
  TONGS_CHECK(slots >= 1 && slots <= 64, "encoder workspace: slots must be in [1, 64], got ", slots);
  if (!impl_) impl_ = new Impl;
  impl_->Reserve(config, slots);
  slots_ = slots;
}

void EncoderWorkspace::ReserveCandidates(std::size_t candidates, std::size_t samples) {
  TONGS_CHECK(impl_, "encoder workspace: Reserve(config, slots) first");
  impl_->ReserveCandidates(candidates, samples);
}

void EncodeImages(const EncoderInputs& in, std::span<const HandPose> poses,
                  const ImageEncoderConfig& config, EncoderWorkspace& ws, const Executor& exec,
                  ImageBatch& out) {
  CheckInputs(in, poses.size(), config, out);
  CheckPoses(poses, in);
  const int need = exec.backend() == Backend::kSerial ? 1 : exec.threads();
  TONGS_CHECK(ws.impl() && ws.slots() >= need, "encoder workspace has ", ws.slots(),
              " slots, executor needs ", need);
  TONGS_CHECK(ws.impl()->Fits(config), "encoder workspace was reserved for a different config");
  if (!encoder_detail::CpuHasFma()) {  // GPD's FMAs in software: correct, slow
    for (std::size_t i = 0; i < poses.size(); ++i) EncodeOneReference(in, poses[i], config, out.image(i));
  } else {
    encoder_detail::EncodeFast(in, poses, config, *ws.impl(), exec, out);
  }
  out.size = poses.size();
}

void EncodeImages(const EncoderInputs& in, const CandidateBatch& batch,
                  const ImageEncoderConfig& config, EncoderWorkspace& ws, const Executor& exec,
                  ImageBatch& out) {
  TONGS_CHECK(ws.impl(), "encoder workspace: Reserve(config, slots) first");
  ws.impl()->ReservePoses(batch.size);
  HandPose* poses = ws.impl()->poses.data();
  for (std::size_t i = 0; i < batch.size; ++i) poses[i] = HandPoseFromBatch(batch, i);
  EncodeImages(in, std::span<const HandPose>(poses, batch.size), config, ws, exec, out);
}

}  // namespace tongs
