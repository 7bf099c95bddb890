// Voxel-grid downsampling (HCR'18 §3.1 "denoise the input clouds by voxelizing").
//
// Each occupied cubic voxel of edge leaf_m becomes one point at the centroid of its points
// (PCL VoxelGrid semantics). GPD's voxelizer is NOT emulated: it snaps to the cell's min corner
// and, through an invalid std::set comparator, keeps duplicate cells (GPD SPEC (b), NOTE 2;
// krylon: 3366 points out, only 2373 distinct). Here every voxel appears exactly once.
//
// Voxel of a point: v = floor((p - min_p) / leaf_m) per axis in float (VoxelCoord below), with
// min_p the cloud's minimum. Output order: voxels by linear key ix + nx (iy + ny iz) ascending,
// which is deterministic and independent of thread count. Centroids are summed in double in
// point-index order; the view index of a voxel is that of its first point. Normals are dropped
// (recomputed after preprocessing).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "geometry/aligned.h"
#include "geometry/cloud.h"
#include "geometry/deadline.h"
#include "geometry/exec.h"

namespace tongs {

struct VoxelConfig {
  bool enabled = true;   ///< downsample at all
  float leaf_m = 0.003f;  ///< voxel edge [m]; GPD's voxel_size 0.003 (SPEC (b))
  template <class V>
  void VisitFields(V& v) {
    v("enabled", enabled);
    v("leaf_m", leaf_m);
  }
  void Validate(std::string_view prefix) const;
};

/// Preallocated buffers of VoxelDownsample (grow to the largest cloud seen, then reused).
struct VoxelWorkspace {
  std::vector<uint64_t> key, key_tmp;      ///< linear voxel key per point
  std::vector<uint32_t> order, order_tmp;  ///< point indices, radix-sorted by key
  std::vector<uint32_t> voxel_start;       ///< CSR: first sorted position of each voxel
  std::vector<uint32_t> hist;              ///< radix histogram
  AlignedVec<float> ox, oy, oz;            ///< centroids
  std::vector<uint16_t> oview;
  void Reserve(std::size_t max_points);
};

/// Voxel coordinate of one axis value (the only formula; the reference uses it too).
inline int64_t VoxelCoord(float v, float min_v, float leaf_m) {
  return static_cast<int64_t>(std::floor((v - min_v) / leaf_m));
}

/// Replaces cloud by its voxel centroids; returns the new size. Parallel over fixed grains;
/// bit-identical for every backend and thread count. Throws tongs::Error (kInvalidInput) if the
/// extent over leaf_m exceeds 2^21 voxels per axis (crop the workspace first). If `deadline`
/// passes first (checked between the passes of the sort), the cloud is left as it was: a caller
/// that passes a deadline checks deadline.Expired() before using it.
std::size_t VoxelDownsample(Cloud& cloud, float leaf_m, const Executor& exec, VoxelWorkspace& ws,
                            const Deadline& deadline = Deadline::Never());

/// Plain serial reference (std::map over voxel coordinates): same points, same order.
Cloud VoxelDownsampleReference(const Cloud& cloud, float leaf_m);

}  // namespace tongs
