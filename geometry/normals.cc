#include "geometry/normals.h"

#include <cmath>

#include "geometry/error.h"

namespace tongs {

void NormalsConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(radius_m) && radius_m > 0.0f, p, "radius_m must be > 0, got ", radius_m);
  TONGS_CHECK(min_neighbors >= 3, p, "min_neighbors must be >= 3 (a plane needs 3 points), got ", min_neighbors);
  TONGS_CHECK(std::isfinite(index_cell_m) && index_cell_m >= 0.0f, p, "index_cell_m must be >= 0, got ",
              index_cell_m);
}

std::size_t EstimateNormals(Cloud& cloud, const NormalsConfig& cfg, const SpatialIndex& index, const Executor& exec,
                            std::vector<uint8_t>& ok) {
  const std::size_t n = cloud.size();
  TONGS_CHECK(index.source_size() == n, "EstimateNormals: index built over ", index.source_size(),
              " points, cloud has ", n);
  ok.resize(n);
  const float r = cfg.radius_m;
  const float* x = cloud.x.data();
  const float* y = cloud.y.data();
  const float* z = cloud.z.data();
  // Fixed grain 256: one task holds ~256 radius queries (~0.1-0.3 ms), enough to amortise TBB.
  exec.ForEach(n, 256, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      const Vec3f p(x[i], y[i], z[i]);
      const std::size_t v = cloud.view_index[i];
      const Vec3f& vp = v < cloud.viewpoints.size() ? cloud.viewpoints[v] : cloud.viewpoints[0];
      Vec3f nrm;
      float curv;
      ok[i] = EstimateNormalAt(
          p, vp, cfg.min_neighbors,
          [&](auto&& add) { index.ForEachInRadius(p, r, [&](uint32_t j, float) { add(x[j], y[j], z[j]); }); }, nrm,
          curv);
      cloud.nx[i] = nrm.x();
      cloud.ny[i] = nrm.y();
      cloud.nz[i] = nrm.z();
      cloud.curvature[i] = curv;
    }
  });
  cloud.set_has_normals(true);
  std::size_t bad = 0;
  for (std::size_t i = 0; i < n; ++i) bad += !ok[i];
  return bad;
}

void EstimateNormalsReference(const Cloud& cloud, const NormalsConfig& cfg, Cloud& out) {
  const std::size_t n = cloud.size();
  out.Resize(n);
  const float r2 = cfg.radius_m * cfg.radius_m;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3f p = cloud.point(i);
    out.set_point(i, p);
    Vec3f nrm;
    float curv;
    EstimateNormalAt(
        p, cloud.viewpoints[cloud.view_index[i]], cfg.min_neighbors,
        [&](auto&& add) {
          for (std::size_t j = 0; j < n; ++j)
            if (SquaredDistance(cloud.x[j], cloud.y[j], cloud.z[j], p.x(), p.y(), p.z()) <= r2)
              add(cloud.x[j], cloud.y[j], cloud.z[j]);
        },
        nrm, curv);
    out.set_normal(i, nrm);
    out.curvature[i] = curv;
  }
  out.set_has_normals(true);
}

}  // namespace tongs
