// The simulated depth camera: pinhole intrinsics, a fixed pose T_base_camera, and a sensor model
// (axial noise growing with depth, lateral jitter, quantisation, dropouts at grazing angles, at
// depth edges and at random). Defaults model a Kinect v2 (the paper's Kinect2, HCR'18 §4): 512x424
// time-of-flight depth, fx ~ fy ~ 365 px, range 0.5-4.5 m, millimetre output.
//
// Camera frame: OpenCV convention, x right, y down, z forward (optical axis); a pixel (u, v) with
// depth z back-projects to z * ((u - cx) / fx, (v - cy) / fy, 1).
#pragma once

#include <cstdint>
#include <string_view>

#include "geometry/config_fields.h"
#include "geometry/io/cloud_io.h"
#include "geometry/types.h"

namespace tongs {

struct CameraIntrinsics {
  int width = 512;     ///< image columns [px] (Kinect v2 depth)
  int height = 424;    ///< image rows [px]
  double fx = 365.0;   ///< focal length along x [px] (Kinect v2 factory ~365)
  double fy = 365.0;   ///< focal length along y [px]
  double cx = 256.0;   ///< principal point x [px] (pixel centres at integer coordinates)
  double cy = 212.0;   ///< principal point y [px]

  template <class V>
  void VisitFields(V& v) {
    v("width", width); v("height", height);
    v("fx", fx); v("fy", fy); v("cx", cx); v("cy", cy);
  }
  void Validate(std::string_view prefix) const;
  /// The geometry/io form (no image size), for CloudFromDepth and the depth readers.
  Intrinsics pinhole() const { return Intrinsics{fx, fy, cx, cy}; }
};

/// Where the camera looks from: a point on a sphere around `target`, looking at it, image "up"
/// toward +z of the base frame. Base frame: z up, table top at z = 0.
struct CameraPoseConfig {
  double distance_m = 0.65;      ///< eye-to-target distance [m] (Kinect v2 over a table: ~0.6-0.8 m; its minimum range is 0.5)
  double elevation_rad = 0.9599; ///< eye elevation above the table plane [rad] (55 deg: oblique, looking down)
  double azimuth_rad = -1.5708;  ///< eye azimuth about +z from +x [rad] (-90 deg: camera on the -y side)
  double target_x_m = 0.0;       ///< look-at point, base frame [m] (the centre of the pile)
  double target_y_m = 0.0;       ///< [m]
  double target_z_m = 0.03;      ///< [m] (a few cm above the table: middle of the objects)

  template <class V>
  void VisitFields(V& v) {
    v("distance_m", distance_m); v("elevation_rad", elevation_rad); v("azimuth_rad", azimuth_rad);
    v("target_x_m", target_x_m); v("target_y_m", target_y_m); v("target_z_m", target_z_m);
  }
  void Validate(std::string_view prefix) const;
  Isometry3 T_base_camera() const;
};

enum class NoiseModel {
  kKinect,  ///< axial Gaussian sigma(z, angle) + lateral jitter + quantisation (Nguyen et al. 2012 form)
  kDex,     ///< GIGA's "dex" noise: multiplicative Gamma(k, theta) + coarse Gaussian field (VGN/GIGA protocols)
  kNone,    ///< exact depth (tests, ground truth)
};
inline constexpr EnumEntry<NoiseModel> kNoiseModelNames[] = {
    {"kinect", NoiseModel::kKinect}, {"dex", NoiseModel::kDex}, {"none", NoiseModel::kNone}};

struct DepthNoiseConfig {
  NoiseModel model = NoiseModel::kKinect;  ///< which noise model (dropouts below apply to all)
  // kKinect: sigma_z = axial_sigma0_m + axial_sigma_z2 * z^2 + angle_sigma_m * theta^2 / (pi/2 - theta)^2
  // (the form Nguyen, Izadi, Lovell 3DIMPVT 2012 fit for Kinect; magnitudes scaled down to the ~1 mm
  // at 1 m reported for Kinect v2 by Fankhauser et al. 2015).
  double axial_sigma0_m = 0.0005;   ///< depth-independent axial std [m]
  double axial_sigma_z2 = 0.0010;   ///< axial std per squared metre of depth [1/m] (1.5 mm total at 1 m)
  double angle_sigma_m = 0.0001;    ///< incidence-angle term scale [m] (grows toward grazing)
  double lateral_sigma_px = 0.3;    ///< std of the sub-pixel ray offset [px]: lateral noise and edge flicker
  double quantisation_m = 0.001;    ///< depth step [m] (Kinect v2 reports mm); 0: off
  // kDex (GIGA `--add-noise dex`, apply_dex_noise after Dex-Net): the whole image is scaled by one
  // factor ~ Gamma(k, theta) (mean 1, std 3.2%), then with probability dex_field_prob a Gaussian
  // field of std dex_field_sigma_m, drawn on a grid 1/dex_field_downsample of the image and
  // bilinearly upsampled, is added to the valid pixels.
  double dex_gamma_shape = 1000.0;  ///< Gamma shape k (mean k*theta = 1)
  double dex_gamma_scale = 0.001;   ///< Gamma scale theta
  double dex_field_prob = 0.5;      ///< probability of adding the correlated field per image
  double dex_field_sigma_m = 0.005; ///< field std [m]
  int dex_field_downsample = 4;     ///< field grid = image size / this (bilinear upsampling)
  // Dropouts (pixel set to 0 = missing), all models.
  double dropout_random = 0.01;         ///< probability a valid pixel goes missing at random
  double grazing_angle_rad = 1.3963;    ///< incidence angle beyond which returns fail (80 deg)
  double grazing_dropout = 0.9;         ///< probability of dropping a pixel beyond grazing_angle_rad
  double edge_jump_m = 0.02;            ///< depth step to a 4-neighbour that marks a depth edge [m]
  double edge_dropout = 0.5;            ///< probability of dropping a pixel on a depth edge (ToF mixed pixels)
  double min_depth_m = 0.5;             ///< nearest valid depth [m] (Kinect v2: 0.5)
  double max_depth_m = 4.5;             ///< farthest valid depth [m] (Kinect v2: 4.5)

  template <class V>
  void VisitFields(V& v) {
    v.Enum("model", model, kNoiseModelNames);
    v("axial_sigma0_m", axial_sigma0_m); v("axial_sigma_z2", axial_sigma_z2);
    v("angle_sigma_m", angle_sigma_m); v("lateral_sigma_px", lateral_sigma_px);
    v("quantisation_m", quantisation_m);
    v("dex_gamma_shape", dex_gamma_shape); v("dex_gamma_scale", dex_gamma_scale);
    v("dex_field_prob", dex_field_prob); v("dex_field_sigma_m", dex_field_sigma_m);
    v("dex_field_downsample", dex_field_downsample);
    v("dropout_random", dropout_random); v("grazing_angle_rad", grazing_angle_rad);
    v("grazing_dropout", grazing_dropout); v("edge_jump_m", edge_jump_m);
    v("edge_dropout", edge_dropout); v("min_depth_m", min_depth_m); v("max_depth_m", max_depth_m);
  }
  void Validate(std::string_view prefix) const;

  /// Exact depth with nothing dropped except out-of-range pixels (ground-truth renders).
  static DepthNoiseConfig Exact();
};

struct CameraConfig {
  CameraIntrinsics intrinsics;  ///< pinhole model
  CameraPoseConfig pose;        ///< fixed view of the table
  DepthNoiseConfig noise;       ///< sensor model

  template <class V>
  void VisitFields(V& v) { v("intrinsics", intrinsics); v("pose", pose); v("noise", noise); }
  void Validate(std::string_view prefix) const;
};

/// A ready camera: intrinsics, pose and sensor model (any T_base_camera, not only a look-at).
struct Camera {
  CameraIntrinsics intrinsics;
  Isometry3 T_base_camera = Isometry3::Identity();  ///< camera (OpenCV axes) -> base
  DepthNoiseConfig noise;

  Vec3 origin_base() const { return T_base_camera.translation(); }
};

/// Validates and builds the camera of a config.
Camera MakeCamera(const CameraConfig& config);

/// T_base_camera of a camera at eye looking at target, image up along up_base (OpenCV axes).
Isometry3 LookAt(const Vec3& eye_base, const Vec3& target_base, const Vec3& up_base = Vec3::UnitZ());

/// The default Kinect-v2-like camera (CameraConfig{}) aimed at `target_base`, e.g. the centre of
/// a mesh scene's workspace a few cm above the table.
CameraConfig KinectCameraConfig(const Vec3& target_base);

/// The VGN/GIGA camera (eval-protocols.md §1.1): 640x480, fx = fy = 540, cx = 320, cy = 240,
/// depth 0.1-2.0 m. Workspace: the 0.3 m cube with x, y in [0, 0.3] and the table at z = 0.
/// side_view (GIGA `--sideview`): r = 0.6 m, polar angle pi/3, azimuth -pi/2, looking at
/// (0.15, 0.15, 0.05) (GIGA's origin (l/2, l/2, l/3) with its table at z = 0.05).
/// Otherwise the first of VGN's six circle views: r = 0.6 m, polar angle pi/6, azimuth 0, looking
/// at (0.15, 0.15, -0.05) (VGN's origin at its z = 0, its table at z = 0.05).
/// Noise: kDex for the GIGA side view (its `--add-noise dex`), kNone for VGN; no dropouts (both
/// render with PyBullet's synthetic camera).
CameraConfig VgnCameraConfig(bool side_view = true);

}  // namespace tongs
