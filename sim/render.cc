#include "sim/render.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "geometry/error.h"
#include "geometry/random.h"

namespace tongs {
namespace {

// Draw slots per pixel (RandomNormal(draw k) consumes bit draws 2k, 2k+1; uniforms use 16+).
enum : uint64_t { kNormLatU = 0, kNormLatV = 1, kNormAxial = 2, kUniRandom = 16, kUniGrazing = 17, kUniEdge = 18 };

constexpr std::size_t kRowGrain = 8;  // rows per parallel chunk (fixed: determinism)

// Wilson-Hilferty: Gamma(k, theta) ~ k theta (1 - 1/(9k) + z / sqrt(9k))^3, accurate to ~1e-4
// relative for k >= 10 (GIGA's k = 1000), and needs one normal draw (no rejection loop).
double GammaSample(double k, double theta, double z) {
  const double c = 1.0 / (9.0 * k);
  const double w = 1.0 - c + z * std::sqrt(c);
  return k * theta * std::max(0.0, w * w * w);
}

}  // namespace

RenderResult Render(const Scene& scene, const Camera& camera, uint64_t seed, const Executor& exec) {
  const RayScene rs = BuildRayScene(scene);
  return Render(rs, camera, seed, exec);
}

RenderResult Render(const RayScene& rs, const Camera& cam, uint64_t seed, const Executor& exec) {
  const CameraIntrinsics& K = cam.intrinsics;
  const DepthNoiseConfig& nc = cam.noise;
  K.Validate("camera.intrinsics.");
  nc.Validate("camera.noise.");
  TONGS_CHECK(cam.T_base_camera.matrix().allFinite(), "camera.T_base_camera must be finite");
  TONGS_CHECK(rs.committed(), "Render: the ray scene is not committed");

  const int W = K.width, H = K.height;
  const std::size_t npix = static_cast<std::size_t>(W) * H;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  std::vector<float> z_true(npix), cos_inc(npix);
  RenderResult out;
  out.intrinsics = K;
  out.T_base_camera = cam.T_base_camera;
  out.label.assign(npix, kNoHit);

  const Mat3f R = cam.T_base_camera.linear().cast<float>();
  const Vec3f o = cam.T_base_camera.translation().cast<float>();
  const float lat = static_cast<float>(nc.lateral_sigma_px);
  const float fx = static_cast<float>(K.fx), fy = static_cast<float>(K.fy);
  const float cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);

  // Pass 1: ray cast. The camera-frame direction has d_z = 1, so the hit distance t in units of
  // |d| equals the camera-frame depth z.
  exec.ForEach(static_cast<std::size_t>(H), kRowGrain, [&](std::size_t v0, std::size_t v1) {
    alignas(64) float ox[16], oy[16], oz[16], dx[16], dy[16], dz[16], t[16], ngx[16], ngy[16], ngz[16];
    alignas(64) uint32_t lab[16];
    std::fill_n(ox, 16, o.x()); std::fill_n(oy, 16, o.y()); std::fill_n(oz, 16, o.z());
    for (std::size_t v = v0; v < v1; ++v) {
      for (int u0 = 0; u0 < W; u0 += 16) {
        const int m = std::min(16, W - u0);
        for (int k = 0; k < m; ++k) {
          const std::size_t pix = v * W + static_cast<std::size_t>(u0 + k);
          float du = 0, dv = 0;
          if (lat > 0) {
            du = lat * RandomNormal(seed, pix, kNormLatU);
            dv = lat * RandomNormal(seed, pix, kNormLatV);
          }
          const Vec3f dc((static_cast<float>(u0 + k) + du - cx) / fx, (static_cast<float>(v) + dv - cy) / fy, 1.0f);
          const Vec3f db = R * dc;
          dx[k] = db.x(); dy[k] = db.y(); dz[k] = db.z();
        }
        rs.Intersect({ox, oy, oz, dx, dy, dz, nullptr, static_cast<std::size_t>(m)}, {t, lab, ngx, ngy, ngz});
        for (int k = 0; k < m; ++k) {
          const std::size_t pix = v * W + static_cast<std::size_t>(u0 + k);
          out.label[pix] = lab[k];
          z_true[pix] = lab[k] == kNoHit ? kInf : t[k];
          const float dn = std::sqrt(dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k]);
          cos_inc[pix] = lab[k] == kNoHit ? 0.f : std::abs(ngx[k] * dx[k] + ngy[k] * dy[k] + ngz[k] * dz[k]) / dn;
        }
      }
    }
  });

  // Image-level draws live past the pixel indices: the dex field switch and its coarse grid.
  const bool dex = nc.model == NoiseModel::kDex;
  const int ds = nc.dex_field_downsample;
  const int gw = W / ds + 2, gh = H / ds + 2;
  const bool dex_field = dex && nc.dex_field_sigma_m > 0 &&
                         RandomUniform(seed, npix, 0) < static_cast<float>(nc.dex_field_prob);
  // GIGA's apply_dex_noise draws ONE Gamma factor per image (a random depth scale, Dex-Net style).
  const double dex_scale =
      dex ? GammaSample(nc.dex_gamma_shape, nc.dex_gamma_scale, RandomNormal(seed, npix, 1)) : 1.0;
  std::vector<float> field;
  if (dex_field) {
    field.resize(static_cast<std::size_t>(gw) * gh);
    for (std::size_t g = 0; g < field.size(); ++g)
      field[g] = static_cast<float>(nc.dex_field_sigma_m) * RandomNormal(seed, npix + 1 + g, 0);
  }

  // Pass 2: sensor model, reading pass-1 neighbours, writing only its own pixels.
  out.depth.width = W;
  out.depth.height = H;
  out.depth.depth_m.assign(npix, 0.0f);
  const float cos_grazing = static_cast<float>(std::cos(nc.grazing_angle_rad));
  const float jump = static_cast<float>(nc.edge_jump_m);
  exec.ForEach(static_cast<std::size_t>(H), kRowGrain, [&](std::size_t v0, std::size_t v1) {
    for (std::size_t v = v0; v < v1; ++v) {
      for (int u = 0; u < W; ++u) {
        const std::size_t pix = v * W + static_cast<std::size_t>(u);
        const float z0 = z_true[pix];
        if (!(z0 < kInf)) continue;
        // Dropouts: random, grazing incidence, and depth edges (mixed pixels at discontinuities).
        if (nc.dropout_random > 0 && RandomUniform(seed, pix, kUniRandom) < static_cast<float>(nc.dropout_random))
          continue;
        if (nc.grazing_dropout > 0 && cos_inc[pix] < cos_grazing &&
            RandomUniform(seed, pix, kUniGrazing) < static_cast<float>(nc.grazing_dropout))
          continue;
        if (nc.edge_dropout > 0) {
          bool edge = false;
          auto check = [&](std::size_t q) { edge = edge || !(std::abs(z_true[q] - z0) <= jump); };
          if (u > 0) check(pix - 1);
          if (u + 1 < W) check(pix + 1);
          if (v > 0) check(pix - W);
          if (v + 1 < static_cast<std::size_t>(H)) check(pix + W);
          if (edge && RandomUniform(seed, pix, kUniEdge) < static_cast<float>(nc.edge_dropout)) continue;
        }
        double z = z0;
        if (nc.model == NoiseModel::kKinect) {
          // sigma(z, theta) after Nguyen et al. 2012; theta clipped short of 90 deg.
          const double theta = std::min(std::acos(std::clamp(static_cast<double>(cos_inc[pix]), 0.0, 1.0)),
                                        std::numbers::pi / 2 - 0.05);
          const double g = theta / (std::numbers::pi / 2 - theta);
          const double sigma = nc.axial_sigma0_m + nc.axial_sigma_z2 * z * z + nc.angle_sigma_m * g * g;
          z += sigma * RandomNormal(seed, pix, kNormAxial);
        } else if (dex) {
          z *= dex_scale;
          if (dex_field) {
            const double gu = static_cast<double>(u) / ds, gv = static_cast<double>(v) / ds;
            const int iu = static_cast<int>(gu), iv = static_cast<int>(gv);
            const double a = gu - iu, b = gv - iv;
            auto F = [&](int x, int y) { return static_cast<double>(field[static_cast<std::size_t>(y) * gw + x]); };
            z += (1 - a) * (1 - b) * F(iu, iv) + a * (1 - b) * F(iu + 1, iv) + (1 - a) * b * F(iu, iv + 1) +
                 a * b * F(iu + 1, iv + 1);
          }
        }
        if (nc.quantisation_m > 0) z = std::round(z / nc.quantisation_m) * nc.quantisation_m;
        if (z < nc.min_depth_m || z > nc.max_depth_m) continue;
        out.depth.depth_m[pix] = static_cast<float>(z);
      }
    }
  });

  out.cloud = DepthToCloud(out.depth, K, cam.T_base_camera, &out.cloud_pixel);
  out.cloud_label.resize(out.cloud_pixel.size());
  for (std::size_t i = 0; i < out.cloud_pixel.size(); ++i) out.cloud_label[i] = out.label[out.cloud_pixel[i]];
  return out;
}

Cloud DepthToCloud(const DepthImage& depth, const CameraIntrinsics& K, const Isometry3& T_base_camera,
                   std::vector<uint32_t>* pixel_index) {
  TONGS_CHECK(depth.width == K.width && depth.height == K.height, "depth image is ", depth.width, "x",
              depth.height, " but the intrinsics say ", K.width, "x", K.height);
  ReadInfo info;
  Cloud cloud = CloudFromDepth(depth, K.pinhole(), T_base_camera, pixel_index ? &info : nullptr);
  if (pixel_index) *pixel_index = std::move(info.source_index);
  return cloud;
}

DemoFrame MakeDemoFrame(uint64_t seed, const CameraConfig& camera, const Executor& exec) {
  DemoFrame f;
  DemoSceneConfig sc;
  sc.seed = seed;
  f.scene = MakeDemoScene(sc);
  f.camera = MakeCamera(camera);
  // The sensor noise gets its own stream so scene and noise seeds never alias.
  f.render = Render(f.scene, f.camera, Mix64(seed ^ 0x6E6F697365ull), exec);
  return f;
}

Cloud DemoCloud(uint64_t seed) { return MakeDemoFrame(seed).render.cloud; }

}  // namespace tongs
