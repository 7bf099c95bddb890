// Synthetic encoder inputs for tests and benchmarks: a ball on a table seen from a camera at the
// origin, 3 mm point spacing, GPD-like 0.10 m neighbour lists (nearest first) and hand poses
// around each sample's normal.
#pragma once

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/random.h"
#include "kernels/candidate_batch.h"
#include "kernels/image_encoder.h"

namespace tongs::test {

struct SyntheticEncoderScene {
  Cloud cloud;
  std::vector<uint32_t> nn_offsets, nn_indices;
  std::vector<HandPose> poses;
  CandidateBatch batch;

  EncoderInputs inputs() const {
    EncoderInputs in;
    in.cloud = cloud.view();
    in.neighbours = {nn_offsets, nn_indices};
    in.viewpoint = Vec3::Zero();
    return in;
  }
};

/// `samples` samples on the ball, `hands_per_sample` poses each (every 7th invalid when
/// `with_invalid`), candidates interleaved across samples (batch order != sample order).
/// `spread_m` widens the range of bottom / center offsets (large values force per-hand regions).
inline SyntheticEncoderScene MakeSyntheticEncoderScene(int samples, int hands_per_sample, uint64_t seed,
                                                       bool with_invalid = false, double spread_m = 0.02) {
  SyntheticEncoderScene s;
  const Vec3 centre(0.02, -0.01, 0.50);
  const double radius = 0.045, step = 0.003;
  // Visible half of the ball (normals toward the camera) and the table plane z = 0.545.
  for (double th = 0; th < M_PI; th += step / radius)
    for (double ph = 0; ph < 2 * M_PI; ph += step / (radius * std::max(std::sin(th), 0.05))) {
      const Vec3 n(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
      const Vec3 p = centre + radius * n;
      if (n.dot(-p) <= 0) continue;  // back-facing
      s.cloud.PushBack(p.cast<float>());
      s.cloud.set_normal(s.cloud.size() - 1, n.cast<float>());
    }
  for (double x = -0.15; x <= 0.15; x += step)
    for (double y = -0.15; y <= 0.15; y += step) {
      const Vec3 p(centre.x() + x, centre.y() + y, 0.545);
      if ((p - centre).head<2>().norm() < radius * 0.9) continue;  // under the ball
      s.cloud.PushBack(p.cast<float>());
      s.cloud.set_normal(s.cloud.size() - 1, Vec3f(0, 0, -1));
    }
  s.cloud.set_has_normals(true);
  const std::size_t n = s.cloud.size();

  std::vector<Vec3> sample_pts;
  s.nn_offsets.push_back(0);
  for (int j = 0; j < samples; ++j) {
    // Samples on the ball's visible cap.
    uint32_t q;
    do {
      q = RandomBelow(static_cast<uint32_t>(n), seed, j, 0);
      seed += 0x9E37;
    } while (s.cloud.z[q] > 0.544f);
    const Vec3 sp = s.cloud.point(q).cast<double>();
    sample_pts.push_back(sp);
    std::vector<std::pair<double, uint32_t>> nb;
    for (uint32_t k = 0; k < n; ++k) {
      const double d2 = (s.cloud.point(k).cast<double>() - sp).squaredNorm();
      if (d2 <= 0.10 * 0.10) nb.push_back({d2, k});
    }
    std::sort(nb.begin(), nb.end());
    for (const auto& e : nb) s.nn_indices.push_back(e.second);
    s.nn_offsets.push_back(static_cast<uint32_t>(s.nn_indices.size()));
  }
  // Hand poses: approach = -cos(t) n + sin(t) b, binormal = sin(t) n + cos(t) b, axis = n x b ...
  for (int h = 0; h < hands_per_sample; ++h)
    for (int j = 0; j < samples; ++j) {
      const Vec3 sp = sample_pts[j];
      const Vec3 nrm = (sp - centre).normalized();
      Vec3 b = nrm.cross(Vec3(0.3, 1, 0.2)).normalized();
      const double rot = RandomUniform(seed, 1000 + j * 64 + h, 1) * 2 * M_PI;
      b = Eigen::AngleAxisd(rot, nrm) * b;
      const Vec3 a = nrm.cross(b);
      const double t = -M_PI / 2 + h * M_PI / 8;
      HandPose p;
      p.R.col(0) = -std::cos(t) * nrm + std::sin(t) * b;
      p.R.col(1) = std::sin(t) * nrm + std::cos(t) * b;
      p.R.col(2) = -a;
      p.sample = sp;
      p.bottom_m = -0.035 - spread_m * RandomUniform(seed, 2000 + j * 64 + h, 2);
      p.center_m = spread_m * (RandomUniform(seed, 3000 + j * 64 + h, 3) - 0.5);
      p.sample_index = static_cast<uint32_t>(j);
      p.valid = !(with_invalid && (s.poses.size() % 7 == 3));
      s.poses.push_back(p);
    }
  // The same poses as a CandidateBatch (float columns) for the batch entry point.
  s.batch.Reserve(s.poses.size());
  s.batch.Resize(s.poses.size());
  for (std::size_t i = 0; i < s.poses.size(); ++i) {
    const HandPose& p = s.poses[i];
    s.batch.set_rotation(i, p.R);
    s.batch.sx[i] = static_cast<float>(p.sample[0]);
    s.batch.sy[i] = static_cast<float>(p.sample[1]);
    s.batch.sz[i] = static_cast<float>(p.sample[2]);
    s.batch.bottom_m[i] = static_cast<float>(p.bottom_m);
    s.batch.center_m[i] = static_cast<float>(p.center_m);
    s.batch.top_m[i] = static_cast<float>(p.bottom_m + 0.06);
    s.batch.sample_index[i] = p.sample_index;
    s.batch.flags[i] = p.valid ? cand::kValid : 0;
  }
  return s;
}

}  // namespace tongs::test
