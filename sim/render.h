// Depth rendering by Embree ray casting (one ray per pixel, 16-ray packets) with the sensor model
// of sim/camera.h, and the embedded demo frame (scene + camera + render) that `tongs detect` uses
// when no input file is given.
//
// Determinism: every random draw is keyed by (seed, pixel index, draw) (geometry/random.h), and
// rows are cut into fixed chunks, so the same scene, camera and seed give bit-identical depth with
// any executor and thread count.
#pragma once

#include <cstdint>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/exec.h"
#include "geometry/io/cloud_io.h"
#include "sim/camera.h"
#include "sim/ray_scene.h"
#include "sim/scene.h"

namespace tongs {

struct RenderResult {
  DepthImage depth;                       ///< the sensor's output: camera z [m], 0 = missing (geometry/io)
  std::vector<uint32_t> label;            ///< per pixel, what the true ray hit: kTableLabel, ObjectLabel(i), kNoHit
  CameraIntrinsics intrinsics;            ///< as rendered
  Isometry3 T_base_camera = Isometry3::Identity();
  Cloud cloud;                            ///< valid pixels back-projected, base frame; viewpoints = {camera origin}
  std::vector<uint32_t> cloud_pixel;      ///< pixel index (v * width + u) of each cloud point
  std::vector<uint32_t> cloud_label;      ///< label of each cloud point (ground-truth segmentation)
};

/// Renders `scene` (table + objects) seen by `camera`; noise and dropouts drawn from `seed`.
RenderResult Render(const Scene& scene, const Camera& camera, uint64_t seed,
                    const Executor& exec = SerialExecutor());
/// Same, on a prebuilt ray scene (reuse across frames and cameras).
RenderResult Render(const RayScene& scene, const Camera& camera, uint64_t seed,
                    const Executor& exec = SerialExecutor());

/// Back-projects the valid pixels (depth > 0) into the base frame, in row-major pixel order, with
/// viewpoints = {camera origin}; no normals. pixel_index (optional) receives v * width + u.
/// (geometry/io CloudFromDepth, after checking the image size against the intrinsics.)
Cloud DepthToCloud(const DepthImage& depth, const CameraIntrinsics& intrinsics, const Isometry3& T_base_camera,
                   std::vector<uint32_t>* pixel_index = nullptr);

/// The embedded demo: the seeded primitive pile, the default Kinect-v2-like camera, one render.
struct DemoFrame {
  Scene scene;
  Camera camera;
  RenderResult render;
};
DemoFrame MakeDemoFrame(uint64_t seed = 1, const CameraConfig& camera = {},
                        const Executor& exec = SerialExecutor());
/// The demo cloud alone (base frame, table at z = 0, viewpoint = camera origin).
Cloud DemoCloud(uint64_t seed = 1);

}  // namespace tongs
