#include "sim/camera.h"

#include <cmath>
#include <numbers>

#include "geometry/error.h"

namespace tongs {

void CameraIntrinsics::Validate(std::string_view p) const {
  TONGS_CHECK(width > 0 && width <= 16384, p, "width must be in [1, 16384], got ", width);
  TONGS_CHECK(height > 0 && height <= 16384, p, "height must be in [1, 16384], got ", height);
  TONGS_CHECK(std::isfinite(fx) && fx > 0, p, "fx must be > 0, got ", fx);
  TONGS_CHECK(std::isfinite(fy) && fy > 0, p, "fy must be > 0, got ", fy);
  TONGS_CHECK(std::isfinite(cx), p, "cx must be finite, got ", cx);
  TONGS_CHECK(std::isfinite(cy), p, "cy must be finite, got ", cy);
}

void CameraPoseConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(distance_m) && distance_m > 0, p, "distance_m must be > 0, got ", distance_m);
  TONGS_CHECK(std::abs(elevation_rad) < std::numbers::pi / 2, p,
              "elevation_rad must be in (-pi/2, pi/2) (straight down has no defined image up), got ",
              elevation_rad);
  TONGS_CHECK(std::isfinite(azimuth_rad), p, "azimuth_rad must be finite, got ", azimuth_rad);
  TONGS_CHECK(std::isfinite(target_x_m) && std::isfinite(target_y_m) && std::isfinite(target_z_m), p,
              "target must be finite, got ", target_x_m, ", ", target_y_m, ", ", target_z_m);
}

Isometry3 CameraPoseConfig::T_base_camera() const {
  const Vec3 target(target_x_m, target_y_m, target_z_m);
  const Vec3 dir(std::cos(elevation_rad) * std::cos(azimuth_rad),
                 std::cos(elevation_rad) * std::sin(azimuth_rad), std::sin(elevation_rad));
  return LookAt(target + distance_m * dir, target);
}

static void CheckProb(std::string_view p, const char* name, double v) {
  TONGS_CHECK(v >= 0 && v <= 1, p, name, " must be in [0, 1], got ", v);
}
static void CheckNonNeg(std::string_view p, const char* name, double v) {
  TONGS_CHECK(std::isfinite(v) && v >= 0, p, name, " must be >= 0, got ", v);
}

void DepthNoiseConfig::Validate(std::string_view p) const {
  CheckNonNeg(p, "axial_sigma0_m", axial_sigma0_m);
  CheckNonNeg(p, "axial_sigma_z2", axial_sigma_z2);
  CheckNonNeg(p, "angle_sigma_m", angle_sigma_m);
  CheckNonNeg(p, "lateral_sigma_px", lateral_sigma_px);
  CheckNonNeg(p, "quantisation_m", quantisation_m);
  TONGS_CHECK(std::isfinite(dex_gamma_shape) && dex_gamma_shape >= 1, p,
              "dex_gamma_shape must be >= 1, got ", dex_gamma_shape);
  TONGS_CHECK(std::isfinite(dex_gamma_scale) && dex_gamma_scale > 0, p,
              "dex_gamma_scale must be > 0, got ", dex_gamma_scale);
  CheckProb(p, "dex_field_prob", dex_field_prob);
  CheckNonNeg(p, "dex_field_sigma_m", dex_field_sigma_m);
  TONGS_CHECK(dex_field_downsample >= 1, p, "dex_field_downsample must be >= 1, got ", dex_field_downsample);
  CheckProb(p, "dropout_random", dropout_random);
  TONGS_CHECK(grazing_angle_rad > 0 && grazing_angle_rad <= std::numbers::pi / 2, p,
              "grazing_angle_rad must be in (0, pi/2], got ", grazing_angle_rad);
  CheckProb(p, "grazing_dropout", grazing_dropout);
  TONGS_CHECK(std::isfinite(edge_jump_m) && edge_jump_m > 0, p, "edge_jump_m must be > 0, got ", edge_jump_m);
  CheckProb(p, "edge_dropout", edge_dropout);
  CheckNonNeg(p, "min_depth_m", min_depth_m);
  TONGS_CHECK(max_depth_m > min_depth_m, p, "min_depth_m must be < max_depth_m, got ", min_depth_m,
              " >= ", max_depth_m);
}

DepthNoiseConfig DepthNoiseConfig::Exact() {
  DepthNoiseConfig c;
  c.model = NoiseModel::kNone;
  c.lateral_sigma_px = 0;
  c.quantisation_m = 0;
  c.dropout_random = 0;
  c.grazing_dropout = 0;
  c.edge_dropout = 0;
  return c;
}

void CameraConfig::Validate(std::string_view p) const {
  intrinsics.Validate(std::string(p) + "intrinsics.");
  pose.Validate(std::string(p) + "pose.");
  noise.Validate(std::string(p) + "noise.");
}

Camera MakeCamera(const CameraConfig& c) {
  c.Validate("camera.");
  return Camera{c.intrinsics, c.pose.T_base_camera(), c.noise};
}

Isometry3 LookAt(const Vec3& eye, const Vec3& target, const Vec3& up) {
  const Vec3 z = (target - eye).normalized();  // optical axis
  TONGS_CHECK(z.allFinite(), "LookAt: eye and target coincide");
  Vec3 x = z.cross(up);  // image right; y = z x x points image-down, away from `up`
  TONGS_CHECK(x.norm() > 1e-9, "LookAt: view direction is parallel to up");
  x.normalize();
  const Vec3 y = z.cross(x);
  Isometry3 T = Isometry3::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

CameraConfig KinectCameraConfig(const Vec3& target) {
  CameraConfig c;
  c.pose.target_x_m = target.x();
  c.pose.target_y_m = target.y();
  c.pose.target_z_m = target.z();
  return c;
}

CameraConfig VgnCameraConfig(bool side_view) {
  CameraConfig c;
  c.intrinsics.width = 640;
  c.intrinsics.height = 480;
  c.intrinsics.fx = c.intrinsics.fy = 540.0;
  c.intrinsics.cx = 320.0;
  c.intrinsics.cy = 240.0;
  c.pose.distance_m = 0.6;  // r = 2 * size, size = 0.3 m
  c.pose.target_x_m = 0.15;
  c.pose.target_y_m = 0.15;
  if (side_view) {
    c.pose.elevation_rad = std::numbers::pi / 2 - std::numbers::pi / 3;
    c.pose.azimuth_rad = -std::numbers::pi / 2;
    c.pose.target_z_m = 0.05;
  } else {
    c.pose.elevation_rad = std::numbers::pi / 2 - std::numbers::pi / 6;
    c.pose.azimuth_rad = 0.0;
    c.pose.target_z_m = -0.05;
  }
  DepthNoiseConfig n = DepthNoiseConfig::Exact();
  n.model = side_view ? NoiseModel::kDex : NoiseModel::kNone;
  n.min_depth_m = 0.1;
  n.max_depth_m = 2.0;
  c.noise = n;
  return c;
}

}  // namespace tongs
