#include "sim/render.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <numbers>

#include "geometry/error.h"
#include "sim_test_util.h"

namespace tongs {
namespace {

Camera ExactCamera() {
  CameraConfig c;
  c.noise = DepthNoiseConfig::Exact();
  return MakeCamera(c);
}

TEST(DemoScene, SameSeedSameSceneOtherSeedOtherScene) {
  DemoSceneConfig c5, c6;
  c5.seed = 5;
  c6.seed = 6;
  const Scene a = MakeDemoScene(c5), b = MakeDemoScene(c5), c = MakeDemoScene(c6);
  ASSERT_EQ(a.objects.size(), 7u);
  bool differs = false;
  for (std::size_t i = 0; i < a.objects.size(); ++i) {
    EXPECT_EQ(a.objects[i].name, b.objects[i].name);
    EXPECT_TRUE(a.objects[i].T_base_object.matrix() == b.objects[i].T_base_object.matrix());
    differs = differs || !(a.objects[i].T_base_object.matrix() == c.objects[i].T_base_object.matrix());
  }
  EXPECT_TRUE(differs);
}

TEST(DemoScene, ObjectsRestOnTableOrEachOtherWithoutOverlap) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    DemoSceneConfig cfg;
    cfg.seed = seed;
    const Scene s = MakeDemoScene(cfg);
    const auto meshes = test::BaseMeshes(s);
    int stacked = 0;
    for (std::size_t i = 0; i < s.objects.size(); ++i) {
      const Aabb b = Bounds(s.objects[i].mesh, s.objects[i].T_base_object);
      EXPECT_GE(b.min.z(), 0.0) << "seed " << seed << " object " << i << " below the table";
      stacked += b.min.z() > 0.005 ? 1 : 0;
      // Supported: dropping it again (against all the others) moves it by at most the gap + sampling slack.
      std::vector<SceneObject> others = s.objects;
      others.erase(others.begin() + static_cast<std::ptrdiff_t>(i));
      const double drop = DropDistance(s.objects[i].mesh, s.objects[i].T_base_object, others, cfg.sample_spacing_m);
      EXPECT_GE(drop, 0.0);
      EXPECT_LE(drop, cfg.contact_gap_m + 2e-3) << "seed " << seed << " object " << i << " floats";
      // No vertex of another object inside this one.
      for (std::size_t j = 0; j < s.objects.size(); ++j) {
        if (j == i) continue;
        for (const auto& v : meshes[1 + j].vertices)
          ASSERT_FALSE(test::InsideMesh(v.cast<double>(), meshes[1 + i]))
              << "seed " << seed << ": object " << j << " penetrates object " << i;
      }
    }
    EXPECT_GT(stacked, 0) << "seed " << seed << ": a pile should stack something";
  }
}

TEST(Render, SameSeedGivesIdenticalDepthBytesAndThreadsAgree) {
  const Scene s = MakeDemoScene();
  CameraConfig cc;
  const Camera cam = MakeCamera(cc);
  const RenderResult a = Render(s, cam, 42);
  const RenderResult b = Render(s, cam, 42);
  const Executor two(Backend::kTbb, 2);
  const RenderResult c = Render(s, cam, 42, two);
  const std::size_t bytes = a.depth.depth_m.size() * sizeof(float);
  ASSERT_EQ(a.depth.depth_m.size(), 512u * 424u);
  EXPECT_EQ(0, std::memcmp(a.depth.depth_m.data(), b.depth.depth_m.data(), bytes));
  EXPECT_EQ(0, std::memcmp(a.depth.depth_m.data(), c.depth.depth_m.data(), bytes));
  EXPECT_EQ(a.label, c.label);
  ASSERT_EQ(a.cloud.size(), c.cloud.size());
  EXPECT_EQ(0, std::memcmp(a.cloud.x.data(), c.cloud.x.data(), a.cloud.size() * sizeof(float)));
  const RenderResult d = Render(s, cam, 43);
  EXPECT_NE(0, std::memcmp(a.depth.depth_m.data(), d.depth.depth_m.data(), bytes));
}

TEST(Render, NoiseFreeCloudLiesOnTheMeshes) {
  const Scene s = MakeDemoScene();
  const RenderResult r = Render(s, ExactCamera(), 1);
  const auto meshes = test::BaseMeshes(s);
  ASSERT_GT(r.cloud.size(), 50000u);
  int on_objects = 0;
  for (std::size_t i = 0; i < r.cloud.size(); i += 97) {
    const uint32_t l = r.cloud_label[i];
    ASSERT_NE(l, kNoHit);
    const double d = test::DistanceToMesh(r.cloud.point(i).cast<double>(), meshes[l]);
    EXPECT_LT(d, 1e-4) << "point " << i << " label " << l;
    on_objects += l != kTableLabel;
  }
  EXPECT_GT(on_objects, 20);
  // Viewpoint is the camera origin.
  ASSERT_EQ(r.cloud.viewpoints.size(), 1u);
  EXPECT_LT((r.cloud.viewpoints[0].cast<double>() - r.T_base_camera.translation()).norm(), 1e-6);
  EXPECT_FALSE(r.cloud.has_normals());
}

TEST(Render, TablePointsAtZeroWithAndWithoutNoise) {
  const Scene s = MakeDemoScene();
  const RenderResult exact = Render(s, ExactCamera(), 1);
  const RenderResult noisy = Render(s, MakeCamera(CameraConfig{}), 1);
  for (const RenderResult* r : {&exact, &noisy}) {
    std::vector<double> absz;
    for (std::size_t i = 0; i < r->cloud.size(); ++i)
      if (r->cloud_label[i] == kTableLabel) absz.push_back(std::abs(r->cloud.z[i]));
    ASSERT_GT(absz.size(), 10000u);
    std::sort(absz.begin(), absz.end());
    const double median = absz[absz.size() / 2];
    if (r == &exact) {
      EXPECT_LT(absz.back(), 1e-4);
    } else {
      EXPECT_GT(median, 1e-5);   // noise is on
      EXPECT_LT(median, 3e-3);   // ~1-2 mm axial sigma at 0.7-1.5 m
    }
  }
}

TEST(Render, RandomDropoutFractionAsConfigured) {
  const Scene s = MakeDemoScene();
  CameraConfig cc;
  cc.noise = DepthNoiseConfig::Exact();
  const RenderResult exact = Render(s, MakeCamera(cc), 3);
  cc.noise.dropout_random = 0.2;
  const RenderResult r = Render(s, MakeCamera(cc), 3);
  // Among pixels the exact sensor returns (hit and in range), the fraction now missing.
  std::size_t valid = 0, missing = 0;
  for (std::size_t p = 0; p < r.label.size(); ++p) {
    if (exact.depth.depth_m[p] == 0.0f) continue;
    ++valid;
    missing += r.depth.depth_m[p] == 0.0f;
    if (r.depth.depth_m[p] != 0.0f) {
      ASSERT_EQ(r.depth.depth_m[p], exact.depth.depth_m[p]);
    }
  }
  ASSERT_GT(valid, 100000u);
  const double frac = static_cast<double>(missing) / static_cast<double>(valid);
  EXPECT_NEAR(frac, 0.2, 0.005);  // binomial std at n = 2e5: 0.0009
}

TEST(Render, GrazingAndEdgeDropoutsRemovePixels) {
  const Scene s = MakeDemoScene();
  CameraConfig cc;
  cc.noise = DepthNoiseConfig::Exact();
  const RenderResult base = Render(s, MakeCamera(cc), 3);
  cc.noise.edge_dropout = 1.0;
  const RenderResult edges = Render(s, MakeCamera(cc), 3);
  EXPECT_LT(edges.cloud.size() + 500, base.cloud.size());
  // Every dropped pixel is next to a depth jump in the exact image.
  const int W = base.depth.width;
  for (std::size_t p = 0; p < base.depth.depth_m.size(); ++p) {
    if (base.depth.depth_m[p] == 0 || edges.depth.depth_m[p] != 0) continue;
    const int u = static_cast<int>(p % W), v = static_cast<int>(p / W);
    float jump = 0;
    for (auto [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
      const int uu = u + du, vv = v + dv;
      if (uu < 0 || vv < 0 || uu >= W || vv >= base.depth.height) continue;
      const float zn = base.depth.at(uu, vv);
      jump = std::max(jump, zn == 0 ? 1e9f : std::abs(zn - base.depth.depth_m[p]));
    }
    ASSERT_GT(jump, static_cast<float>(cc.noise.edge_jump_m)) << "pixel " << u << "," << v;
  }
}

// The renderer against closed-form ray casts: a camera straight above the table sees z = height
// everywhere; a sphere's depth is the near root of |o + t d - c| = r.
TEST(Render, AgreesWithAnalyticPlaneAndSphere) {
  Scene s;
  SceneObject ball;
  const double r = 0.05;
  ball.mesh = MakeSphere(r, 96, 192);  // chordal error r (1 - cos(pi/96)) ~ 0.03 mm
  ball.T_base_object.translation() = Vec3(0.1, 0.05, r);
  s.objects.push_back(ball);
  Camera cam;
  cam.noise = DepthNoiseConfig::Exact();
  cam.noise.min_depth_m = 0.1;
  cam.T_base_camera = LookAt(Vec3(0.0, 0.0, 0.8), Vec3(0.0, 0.0, 0.0), Vec3::UnitY());
  const RenderResult res = Render(s, cam, 0);
  const CameraIntrinsics& K = cam.intrinsics;
  int sphere_px = 0, plane_px = 0;
  const Vec3 o = cam.T_base_camera.translation(), c = ball.T_base_object.translation();
  for (int v = 0; v < K.height; v += 3)
    for (int u = 0; u < K.width; u += 3) {
      const float z = res.depth.at(u, v);
      const Vec3 d = cam.T_base_camera.linear() * Vec3((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
      // Sphere: t^2 |d|^2 + 2 t d.(o - c) + |o - c|^2 - r^2 = 0, and t = camera depth since d_z = 1.
      const double A = d.squaredNorm(), B = 2 * d.dot(o - c), C = (o - c).squaredNorm() - r * r;
      const double disc = B * B - 4 * A * C;
      const double t_sphere = disc > 0 ? (-B - std::sqrt(disc)) / (2 * A) : 1e9;
      const double t_plane = -o.z() / d.z();
      if (t_sphere < t_plane) {
        if (disc < 1e-4 * B * B) continue;  // silhouette: tessellation decides
        ++sphere_px;
        EXPECT_NEAR(z, t_sphere, 2e-4) << u << "," << v;
      } else {
        ++plane_px;
        EXPECT_NEAR(z, t_plane, 2e-5 * t_plane) << u << "," << v;
      }
    }
  EXPECT_GT(sphere_px, 100);
  EXPECT_GT(plane_px, 10000);
}

// GIGA's dex noise: one Gamma(1000, 0.001) depth scale per image (std 1/sqrt(1000) = 3.2%), and
// with probability 0.5 a smooth additive field.
TEST(Render, DexNoiseScalesTheWholeImageByOneGammaFactor) {
  Scene s;  // table only
  CameraConfig cc = VgnCameraConfig(true);
  cc.intrinsics.width = 64;
  cc.intrinsics.height = 48;
  cc.intrinsics.fx = cc.intrinsics.fy = 54.0;
  cc.intrinsics.cx = 32.0;
  cc.intrinsics.cy = 24.0;
  cc.noise.max_depth_m = 5.0;
  Camera exact_cam = MakeCamera(cc);
  exact_cam.noise = DepthNoiseConfig::Exact();
  exact_cam.noise.max_depth_m = 5.0;
  const RenderResult exact = Render(s, exact_cam, 0);
  Camera cam = MakeCamera(cc);
  cam.noise.dex_field_prob = 0.0;
  std::vector<double> factors;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    const RenderResult r = Render(s, cam, seed);
    double f = -1;
    for (std::size_t p = 0; p < r.depth.depth_m.size(); ++p) {
      if (exact.depth.depth_m[p] == 0) continue;
      const double ratio = r.depth.depth_m[p] / exact.depth.depth_m[p];
      if (f < 0) f = ratio;
      ASSERT_NEAR(ratio, f, 1e-6) << "seed " << seed;  // one factor for the whole image
    }
    factors.push_back(f);
  }
  double mean = 0, var = 0;
  for (double f : factors) mean += f / factors.size();
  for (double f : factors) var += (f - mean) * (f - mean) / (factors.size() - 1);
  EXPECT_NEAR(mean, 1.0, 0.01);
  EXPECT_NEAR(std::sqrt(var), 0.0316, 0.006);
  // With the field on, depth differs from the pure scale by a smooth field of ~5 mm.
  cam.noise.dex_field_prob = 1.0;
  const RenderResult f = Render(s, cam, 1);
  cam.noise.dex_field_prob = 0.0;
  const RenderResult g = Render(s, cam, 1);
  double sq = 0;
  int n = 0;
  for (std::size_t p = 0; p < f.depth.depth_m.size(); ++p) {
    if (g.depth.depth_m[p] == 0 || f.depth.depth_m[p] == 0) continue;
    sq += std::pow(f.depth.depth_m[p] - g.depth.depth_m[p], 2);
    ++n;
  }
  ASSERT_GT(n, 1000);
  EXPECT_GT(std::sqrt(sq / n), 0.002);
  EXPECT_LT(std::sqrt(sq / n), 0.009);
}

TEST(Render, DepthToCloudBackProjectsPixelCentres) {
  DepthImage d;
  d.width = 4;
  d.height = 3;
  d.depth_m.assign(12, 0.f);
  d.depth_m[1 * 4 + 2] = 2.0f;
  CameraIntrinsics K;
  K.width = 4;
  K.height = 3;
  K.fx = 100;
  K.fy = 200;
  K.cx = 1.5;
  K.cy = 1.0;
  std::vector<uint32_t> pix;
  const Cloud c = DepthToCloud(d, K, Isometry3::Identity(), &pix);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(pix[0], 6u);
  EXPECT_FLOAT_EQ(c.x[0], 2.0f * 0.5f / 100);
  EXPECT_FLOAT_EQ(c.y[0], 0.0f);
  EXPECT_FLOAT_EQ(c.z[0], 2.0f);
  K.width = 5;
  EXPECT_THROW(DepthToCloud(d, K, Isometry3::Identity()), Error);
}

TEST(Render, DemoCloudIsTheDemoFrameCloud) {
  const Cloud a = DemoCloud(7);
  const DemoFrame f = MakeDemoFrame(7);
  ASSERT_EQ(a.size(), f.render.cloud.size());
  EXPECT_EQ(0, std::memcmp(a.z.data(), f.render.cloud.z.data(), a.size() * sizeof(float)));
  // Kinect-like view of a tabletop: most pixels valid, the table dominates, objects visible.
  EXPECT_GT(a.size(), 512u * 424u / 2);
  std::size_t obj = 0;
  for (uint32_t l : f.render.cloud_label) obj += (l != kTableLabel);
  EXPECT_GT(obj, 1500u);
}

TEST(CameraConfig, ValidationNamesTheField) {
  CameraConfig c;
  c.noise.min_depth_m = 5.0;
  try {
    MakeCamera(c);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera.noise.min_depth_m"), std::string::npos) << e.what();
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
  }
  c = CameraConfig{};
  c.intrinsics.fx = -1;
  EXPECT_THROW(MakeCamera(c), Error);
  DemoSceneConfig d;
  d.n_objects = -1;
  EXPECT_THROW(MakeDemoScene(d), Error);
}

TEST(CameraConfig, KinectCameraLooksAtItsTargetFromAbove) {
  const Vec3 target(0.15, 0.15, 0.05);
  const Camera cam = MakeCamera(KinectCameraConfig(target));
  const Vec3 eye = cam.origin_base();
  EXPECT_NEAR((eye - target).norm(), 0.65, 1e-9);
  EXPECT_GT(eye.z(), 0.5);  // looking down at the table from above
  EXPECT_NEAR(cam.T_base_camera.linear().col(2).dot((target - eye).normalized()), 1.0, 1e-9);
  // Image x axis is horizontal (no roll), y points down the table.
  EXPECT_NEAR(cam.T_base_camera.linear().col(0).z(), 0.0, 1e-12);
  EXPECT_LT(cam.T_base_camera.linear().col(1).z(), 0.0);
  EXPECT_EQ(cam.intrinsics.width, 512);
  EXPECT_EQ(cam.intrinsics.height, 424);
}

TEST(CameraConfig, VgnCameraLooksAtTheWorkspace) {
  for (bool side : {true, false}) {
    const Camera cam = MakeCamera(VgnCameraConfig(side));
    EXPECT_EQ(cam.intrinsics.width, 640);
    EXPECT_DOUBLE_EQ(cam.intrinsics.fx, 540.0);
    const Vec3 eye = cam.origin_base();
    const Vec3 target(0.15, 0.15, side ? 0.05 : -0.05);
    EXPECT_NEAR((eye - target).norm(), 0.6, 1e-9);
    // Optical axis through the target; polar angle pi/3 (side) or pi/6 from +z.
    const Vec3 axis = cam.T_base_camera.linear().col(2);
    EXPECT_NEAR(axis.dot((target - eye).normalized()), 1.0, 1e-9);
    EXPECT_NEAR(std::acos((eye - target).normalized().z()), side ? std::numbers::pi / 3 : std::numbers::pi / 6, 1e-9);
  }
}

}  // namespace
}  // namespace tongs
