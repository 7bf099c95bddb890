// Pictures for people: the cloud seen from the camera, with grasps drawn as gripper outlines
// coloured by score. OpenCV lives here, at the edge, and nowhere in the core.
#pragma once

#include <string>
#include <vector>

#include "engine/types.h"
#include "geometry/cloud.h"

namespace tongs::cli {

/// A pinhole view to draw through (a sim camera, or one fitted to the cloud).
struct ViewCamera {
  int width = 640, height = 480;
  double fx = 525, fy = 525, cx = 319.5, cy = 239.5;
  Isometry3 T_base_camera = Isometry3::Identity();  ///< camera looks along its +z
};

/// The view through a camera whose intrinsics K have width, height, fx, fy, cx, cy [px]
/// (sim::CameraIntrinsics), at pose T_base_camera.
template <class K>
ViewCamera ViewThrough(const K& k, const Isometry3& T_base_camera) {
  return {k.width, k.height, k.fx, k.fy, k.cx, k.cy, T_base_camera};
}

/// A camera at the cloud's first viewpoint looking at its centroid, focal length fitted so
/// every point is in view.
ViewCamera FitCamera(const Cloud& cloud, int width = 640, int height = 480);

/// Zooms `cam` (same pose) so that the given points fill about `fill` of the image: a picture
/// of a tabletop pile from a fixed Kinect pose is mostly table otherwise.
ViewCamera ZoomToFit(const ViewCamera& cam, const Cloud& focus, double fill = 0.6);

struct DrawOptions {
  const Cloud* highlight = nullptr;  ///< drawn bright over the (dimmed) context cloud, e.g. the
                                     ///< preprocessed points the planner used; null: none
  double half_opening_m = 0.055;  ///< finger centre-line offset from the palm centre [m]
  int max_grasps = 10;            ///< grasps drawn (best last, on top)
  std::string title;              ///< printed in the top-left corner
};

/// Writes a PNG: points coloured by depth (shaded by normal when present), grasps as outlines
/// (palm, two fingers, approach stem) from red (lowest shown score) to green (best), best one
/// thicker and labelled 1. Throws tongs::Error(kIo) if the file cannot be written.
void DrawScene(const std::string& png_path, const Cloud& cloud, const ViewCamera& cam,
               const std::vector<Grasp>& grasps, const DrawOptions& opt);

/// A line chart of the best grasp's score against the deadline (log x axis), with the share of
/// partial results as grey bars and the median latency printed per point. NaN scores (no grasp)
/// are left out. Throws tongs::Error(kIo) if the file cannot be written.
void DrawDeadlinePlot(const std::string& png_path, const std::vector<double>& deadline_ms,
                      const std::vector<double>& best_score, const std::vector<double>& partial_share,
                      const std::vector<double>& latency_ms, const std::string& title);

/// Grouped bars: one group per label (e.g. a variant), one bar per series (e.g. success rate and
/// completion), values in percent [0, 100] printed above the bars. Throws tongs::Error(kIo).
void DrawBarChart(const std::string& png_path, const std::vector<std::string>& labels,
                  const std::vector<std::string>& series, const std::vector<std::vector<double>>& values_percent,
                  const std::string& title);

}  // namespace tongs::cli
