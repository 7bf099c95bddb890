// Internal helpers shared by the readers in geometry/io (not a public header).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "geometry/cloud.h"
#include "geometry/error.h"
#include "geometry/io/cloud_io.h"

namespace tongs::io_detail {

/// Builds a Cloud from n source points. get(i, p, nrm) fills p[3] (and nrm[3] when with_normals).
/// Drops points with a non-finite coordinate; keeps normals only if every kept one is finite.
/// Sets viewpoint 0, applies T_base_file, and fills info (counts, source_index).
template <class Get>
Cloud BuildCloud(std::size_t n, bool with_normals, const Vec3f& viewpoint, const Isometry3& T_base_file,
                 ReadInfo* info, Get&& get) {
  Cloud c;
  c.Resize(n);
  std::size_t o = 0;
  bool normals_ok = with_normals;
  if (info) info->source_index.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    float p[3] = {0, 0, 0}, q[3] = {0, 0, 0};
    get(i, p, q);
    if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) continue;
    c.x[o] = p[0]; c.y[o] = p[1]; c.z[o] = p[2];
    if (with_normals) {
      if (!(std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]))) normals_ok = false;
      c.nx[o] = q[0]; c.ny[o] = q[1]; c.nz[o] = q[2];
    }
    if (info) info->source_index[o] = static_cast<uint32_t>(i);
    ++o;
  }
  c.Resize(o);
  if (!normals_ok) {
    std::fill(c.nx.begin(), c.nx.end(), 0.0f);
    std::fill(c.ny.begin(), c.ny.end(), 0.0f);
    std::fill(c.nz.begin(), c.nz.end(), 0.0f);
  }
  c.set_has_normals(normals_ok);
  c.viewpoints.assign(1, viewpoint);
  if (!T_base_file.matrix().isIdentity(0.0)) c.Transform(T_base_file);
  if (info) {
    info->points_in_file = n;
    info->dropped_non_finite = n - o;
    info->had_normals = with_normals;
    info->source_index.resize(o);
  }
  return c;
}

/// Lower-case file extension including the dot ("" when none).
std::string LowerExtension(const std::string& path);

}  // namespace tongs::io_detail
