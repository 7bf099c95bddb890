#include "draw.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/error.h"

namespace tongs::cli {

namespace {
void WritePng(const std::string& png_path, const cv::Mat& img) {
  bool written = false;
  try {
    written = cv::imwrite(png_path, img);
  } catch (const cv::Exception& e) {
    throw IoError("cannot write ", png_path, ": ", e.what());
  }
  if (!written) throw IoError("cannot write ", png_path);
}
}  // namespace

namespace {

struct Projector {
  explicit Projector(const ViewCamera& c) : cam(c), T_camera_base(c.T_base_camera.inverse()) {}
  // Returns false behind the camera.
  bool operator()(const Vec3& p_base, cv::Point2d& px, double* depth = nullptr) const {
    const Vec3 p = T_camera_base * p_base;
    if (p.z() <= 1e-6) return false;
    px = {cam.fx * p.x() / p.z() + cam.cx, cam.fy * p.y() / p.z() + cam.cy};
    if (depth) *depth = p.z();
    return true;
  }
  const ViewCamera& cam;
  Isometry3 T_camera_base;
};

cv::Scalar ScoreColour(double t) {  // t in [0, 1]: red -> yellow -> green (BGR)
  t = std::clamp(t, 0.0, 1.0);
  return t < 0.5 ? cv::Scalar(0, 510 * t, 255) : cv::Scalar(0, 255, 255 - 510 * (t - 0.5));
}

}  // namespace

ViewCamera FitCamera(const Cloud& cloud, int width, int height) {
  ViewCamera cam;
  cam.width = width;
  cam.height = height;
  cam.cx = (width - 1) * 0.5;
  cam.cy = (height - 1) * 0.5;
  if (cloud.empty()) return cam;
  Vec3 centroid = Vec3::Zero();
  for (std::size_t i = 0; i < cloud.size(); ++i) centroid += cloud.point(i).cast<double>();
  centroid /= static_cast<double>(cloud.size());
  const Vec3 eye = cloud.viewpoints.empty() ? Vec3(Vec3::Zero()) : Vec3(cloud.viewpoints[0].cast<double>());
  Vec3 forward = centroid - eye;
  if (forward.norm() < 1e-6) forward = Vec3::UnitZ();
  forward.normalize();
  // Image "down" is the base frame's -z projected off the view direction (z up in base frames
  // from sim; camera-frame clouds have y down, which this also handles).
  Vec3 down = std::abs(forward.z()) < 0.95 ? Vec3(-Vec3::UnitZ()) : Vec3(Vec3::UnitY());
  if (eye.isZero() && std::abs(forward.z()) > 0.5) down = Vec3::UnitY();  // camera-frame cloud
  down = (down - down.dot(forward) * forward).normalized();
  const Vec3 right = down.cross(forward);
  cam.T_base_camera.linear().col(0) = right;
  cam.T_base_camera.linear().col(1) = down;
  cam.T_base_camera.linear().col(2) = forward;
  cam.T_base_camera.translation() = eye;
  // Focal length that fits every point with a 5% margin.
  const Isometry3 T_camera_base = cam.T_base_camera.inverse();
  double need = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Vec3 p = T_camera_base * cloud.point(i).cast<double>();
    if (p.z() <= 1e-3) continue;
    need = std::max({need, std::abs(p.x() / p.z()) / (0.5 * width), std::abs(p.y() / p.z()) / (0.5 * height)});
  }
  cam.fx = cam.fy = need > 0 ? 0.95 / need : 525.0;
  return cam;
}

ViewCamera ZoomToFit(const ViewCamera& cam, const Cloud& focus, double fill) {
  const Projector project(cam);
  double u0 = std::numeric_limits<double>::infinity(), v0 = u0, u1 = -u0, v1 = -u0;
  for (std::size_t i = 0; i < focus.size(); ++i) {
    cv::Point2d px;
    if (!project(focus.point(i).cast<double>(), px)) continue;
    u0 = std::min(u0, px.x), u1 = std::max(u1, px.x), v0 = std::min(v0, px.y), v1 = std::max(v1, px.y);
  }
  if (!(u1 > u0 && v1 > v0)) return cam;
  const double s = std::min(fill * cam.width / (u1 - u0), fill * cam.height / (v1 - v0));
  if (s <= 1.0) return cam;
  // Scale about the box centre, then move the centre to the image centre.
  ViewCamera z = cam;
  const double uc = 0.5 * (u0 + u1), vc = 0.5 * (v0 + v1);
  z.fx = cam.fx * s;
  z.fy = cam.fy * s;
  z.cx = (cam.cx - uc) * s + 0.5 * (cam.width - 1);
  z.cy = (cam.cy - vc) * s + 0.5 * (cam.height - 1);
  return z;
}

void DrawScene(const std::string& png_path, const Cloud& cloud, const ViewCamera& cam,
               const std::vector<Grasp>& grasps, const DrawOptions& opt) {
  cv::Mat img(cam.height, cam.width, CV_8UC3, cv::Scalar(40, 40, 40));
  cv::Mat zbuf(cam.height, cam.width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
  const Projector project(cam);
  double zmin = std::numeric_limits<double>::infinity(), zmax = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    cv::Point2d px;
    double z;
    if (project(cloud.point(i).cast<double>(), px, &z)) zmin = std::min(zmin, z), zmax = std::max(zmax, z);
  }
  const Vec3 view_dir = cam.T_base_camera.linear().col(2);
  // Splat size grows with the zoom so that surfaces stay closed.
  const int splat = std::clamp(static_cast<int>(std::lround(cam.fx / 400.0)) + 1, 2, 6);
  auto splat_cloud = [&](const Cloud& c, bool dim) {
    for (std::size_t i = 0; i < c.size(); ++i) {
      cv::Point2d px;
      double z;
      if (!project(c.point(i).cast<double>(), px, &z)) continue;
      const int u = static_cast<int>(std::lround(px.x)), v = static_cast<int>(std::lround(px.y));
      const double t = zmax > zmin ? std::clamp((z - zmin) / (zmax - zmin), 0.0, 1.0) : 0.5;
      double shade = 1.0;
      if (c.has_normals()) shade = 0.35 + 0.65 * std::abs(c.normal(i).cast<double>().dot(view_dir));
      // Context: grey by depth. Highlight: near = warm, far = cool, shaded by the normal.
      const cv::Vec3b colour =
          dim ? cv::Vec3b(static_cast<uchar>(110 - 50 * t), static_cast<uchar>(110 - 50 * t), static_cast<uchar>(110 - 50 * t))
              : cv::Vec3b(static_cast<uchar>(shade * (80 + 175 * t)), static_cast<uchar>(shade * (120 + 60 * (1 - t))),
                          static_cast<uchar>(shade * (230 - 150 * t)));
      const float zf = static_cast<float>(dim ? z : z - 0.002);  // highlight wins near-ties
      for (int dv = 0; dv < splat; ++dv)
        for (int du = 0; du < splat; ++du) {
          const int uu = u + du - splat / 2, vv = v + dv - splat / 2;
          if (uu < 0 || vv < 0 || uu >= cam.width || vv >= cam.height) continue;
          if (zf < zbuf.at<float>(vv, uu)) {
            zbuf.at<float>(vv, uu) = zf;
            img.at<cv::Vec3b>(vv, uu) = colour;
          }
        }
    }
  };
  splat_cloud(cloud, opt.highlight != nullptr);
  if (opt.highlight) splat_cloud(*opt.highlight, false);
  const int n = std::min<int>(static_cast<int>(grasps.size()), opt.max_grasps);
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (int k = 0; k < n; ++k) lo = std::min(lo, grasps[k].score), hi = std::max(hi, grasps[k].score);
  for (int k = n - 1; k >= 0; --k) {  // best drawn last, on top
    const Grasp& g = grasps[k];
    const Mat3 R = g.T_base_grasp.linear();
    const Vec3 o = g.T_base_grasp.translation();
    const Vec3 a = R.col(0), b = R.col(1);
    const double L = g.finger_length_m > 0 ? g.finger_length_m : 0.06, h = opt.half_opening_m;
    const Vec3 pts[6] = {o - 0.04 * a, o, o - h * b, o + h * b, o - h * b + L * a, o + h * b + L * a};
    cv::Point2d px[6];
    bool ok = true;
    for (int j = 0; j < 6; ++j) ok = ok && project(pts[j], px[j]);
    if (!ok) continue;
    const double t = hi > lo ? (g.score - lo) / (hi - lo) : 1.0;
    const cv::Scalar colour = ScoreColour(t);
    const int thick = k == 0 ? 3 : 1;
    auto line = [&](int i, int j) { cv::line(img, px[i], px[j], cv::Scalar(0, 0, 0), thick + 2, cv::LINE_AA);
                                    cv::line(img, px[i], px[j], colour, thick, cv::LINE_AA); };
    line(0, 1);
    line(2, 3);
    line(2, 4);
    line(3, 5);
    if (k < 3) cv::putText(img, std::to_string(k + 1), px[0] + cv::Point2d(4, -4), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                           cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  if (!opt.title.empty())
    cv::putText(img, opt.title, {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  if (n > 0) {
    char legend[96];
    std::snprintf(legend, sizeof legend, "%d grasps, score %.1f (red) .. %.1f (green)", n, lo, hi);
    cv::putText(img, legend, {8, cam.height - 10}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(230, 230, 230), 1,
                cv::LINE_AA);
  }
  WritePng(png_path, img);
}

void DrawDeadlinePlot(const std::string& png_path, const std::vector<double>& deadline_ms,
                      const std::vector<double>& best_score, const std::vector<double>& partial_share,
                      const std::vector<double>& latency_ms, const std::string& title) {
  const int W = 760, H = 440, left = 70, right = 20, top = 40, bottom = 60;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const double x0 = std::log10(deadline_ms.front()), x1 = std::log10(deadline_ms.back());
  double y0 = std::numeric_limits<double>::infinity(), y1 = -y0;
  for (double v : best_score)
    if (std::isfinite(v)) y0 = std::min(y0, v), y1 = std::max(y1, v);
  if (!(y1 > y0)) y0 = (std::isfinite(y0) ? y0 : 0) - 1, y1 = y0 + 2;
  const double pad = 0.1 * (y1 - y0);
  y0 -= pad, y1 += pad;
  auto X = [&](double ms) { return left + (std::log10(ms) - x0) / (x1 - x0) * (W - left - right); };
  auto Y = [&](double v) { return top + (y1 - v) / (y1 - y0) * (H - top - bottom); };
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225), line(40, 130, 40), bar(200, 200, 200);
  for (std::size_t i = 0; i < deadline_ms.size(); ++i) {  // partial share: bars from the bottom
    const double x = X(deadline_ms[i]), h = partial_share[i] * (H - top - bottom);
    cv::rectangle(img, cv::Point2d(x - 8, H - bottom - h), cv::Point2d(x + 8, H - bottom), bar, cv::FILLED);
    cv::line(img, {static_cast<int>(x), top}, {static_cast<int>(x), H - bottom}, grid, 1);
    char lab[32];
    std::snprintf(lab, sizeof lab, "%g", deadline_ms[i]);
    cv::putText(img, lab, cv::Point2d(x - 10, H - bottom + 18), cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1, cv::LINE_AA);
  }
  for (int k = 0; k <= 4; ++k) {
    const double v = y0 + (y1 - y0) * k / 4.0;
    cv::line(img, cv::Point2d(left, Y(v)), cv::Point2d(W - right, Y(v)), grid, 1);
    char lab[32];
    std::snprintf(lab, sizeof lab, "%.2f", v);
    cv::putText(img, lab, cv::Point2d(8, Y(v) + 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {W - right, H - bottom}, axis, 1);
  cv::Point2d prev(-1, -1);
  for (std::size_t i = 0; i < deadline_ms.size(); ++i) {
    if (!std::isfinite(best_score[i])) {
      prev = {-1, -1};
      continue;
    }
    const cv::Point2d p(X(deadline_ms[i]), Y(best_score[i]));
    if (prev.x >= 0) cv::line(img, prev, p, line, 2, cv::LINE_AA);
    cv::circle(img, p, 4, line, cv::FILLED, cv::LINE_AA);
    char lab[32];
    std::snprintf(lab, sizeof lab, "%.0f ms", latency_ms[i]);
    cv::putText(img, lab, p + cv::Point2d(-14, -9), cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(90, 90, 90), 1, cv::LINE_AA);
    prev = p;
  }
  cv::putText(img, "best grasp score S vs deadline: " + title, {left, 24}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1,
              cv::LINE_AA);
  cv::putText(img, "deadline [ms] (log)   grey bars: share of partial results   labels: median latency",
              {left, H - 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1, cv::LINE_AA);
  WritePng(png_path, img);
}

void DrawBarChart(const std::string& png_path, const std::vector<std::string>& labels,
                  const std::vector<std::string>& series, const std::vector<std::vector<double>>& values,
                  const std::string& title) {
  const int group_w = 40 + 34 * static_cast<int>(series.size());
  const int left = 60, right = 20, top = 50, bottom = 120;
  const int W = std::max(520, left + right + group_w * static_cast<int>(labels.size())), H = 420;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  const cv::Scalar colours[] = {{180, 120, 40}, {60, 160, 60}, {40, 90, 200}, {150, 60, 150}};
  auto Y = [&](double pct) { return top + (100.0 - pct) / 100.0 * (H - top - bottom); };
  for (int k = 0; k <= 5; ++k) {
    const double v = 20.0 * k;
    cv::line(img, cv::Point2d(left, Y(v)), cv::Point2d(W - right, Y(v)), grid, 1);
    cv::putText(img, std::to_string(static_cast<int>(v)) + "%", cv::Point2d(12, Y(v) + 4), cv::FONT_HERSHEY_SIMPLEX,
                0.4, axis, 1, cv::LINE_AA);
  }
  for (std::size_t g = 0; g < labels.size(); ++g) {
    const int x0 = left + static_cast<int>(g) * group_w + 20;
    for (std::size_t s = 0; s < series.size(); ++s) {
      const double v = std::clamp(s < values.size() && g < values[s].size() ? values[s][g] : 0.0, 0.0, 100.0);
      const int x = x0 + 34 * static_cast<int>(s);
      cv::rectangle(img, cv::Point2d(x, Y(v)), cv::Point2d(x + 28, Y(0)), colours[s % 4], cv::FILLED);
      char lab[16];
      std::snprintf(lab, sizeof lab, "%.0f", v);
      cv::putText(img, lab, cv::Point2d(x + 3, Y(v) - 4), cv::FONT_HERSHEY_SIMPLEX, 0.38, axis, 1, cv::LINE_AA);
    }
    // Labels written downwards at 45 degrees would need rotation; stack long names in two lines.
    const std::string& name = labels[g];
    const std::size_t cut = name.size() > 14 ? name.find('+') : std::string::npos;
    cv::putText(img, name.substr(0, cut), cv::Point2d(x0, H - bottom + 18), cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1,
                cv::LINE_AA);
    if (cut != std::string::npos)
      cv::putText(img, name.substr(cut), cv::Point2d(x0, H - bottom + 34), cv::FONT_HERSHEY_SIMPLEX, 0.4, axis, 1,
                  cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {W - right, static_cast<int>(Y(0))}, axis, 1);
  cv::putText(img, title, {left, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.55, axis, 1, cv::LINE_AA);
  for (std::size_t s = 0; s < series.size(); ++s) {
    const cv::Point legend(left + 190 * static_cast<int>(s), H - 30);
    cv::rectangle(img, legend, legend + cv::Point(14, -10), colours[s % 4], cv::FILLED);
    cv::putText(img, series[s], legend + cv::Point(20, 0), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1, cv::LINE_AA);
  }
  WritePng(png_path, img);
}

}  // namespace tongs::cli
