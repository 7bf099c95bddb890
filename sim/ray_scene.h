// Embree triangle scene for the simulator: meshes placed in the base frame, each with a label,
// intersected by batches of rays in structure-of-arrays form (16-wide packets, rtcIntersect16).
//
// Determinism: a batch is cut into fixed 16-ray packets (the tail masked), so a ray's hit does
// not depend on how callers split the work across threads. Embree types stay in ray_scene.cc.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>

#include "geometry/types.h"
#include "sim/mesh.h"

namespace tongs {

inline constexpr uint32_t kNoHit = 0xFFFFFFFFu;  ///< RayHits::label of a ray that hit nothing

/// Rays in SoA form: origin, direction (any length; t is in units of |dir|), far limit.
struct RayBatchView {
  const float *ox, *oy, *oz;
  const float *dx, *dy, *dz;
  const float* tfar;  ///< may be null: +inf
  std::size_t n = 0;
};

/// Hit outputs for a RayBatchView, caller-owned arrays of at least n entries.
struct RayHitsOut {
  float* t;            ///< hit distance in units of |dir|; +inf on a miss
  uint32_t* label;     ///< label of the mesh hit, kNoHit on a miss
  float *ngx, *ngy, *ngz;  ///< unit geometric normal, base frame (may be null); 0 on a miss
};

class RayScene {
 public:
  RayScene();
  ~RayScene();
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;

  /// Adds mesh transformed by T_base_mesh, reported as `label` when hit. Invalidates Commit().
  void AddMesh(const TriangleMesh& mesh, const Isometry3& T_base_mesh, uint32_t label);
  /// Builds the BVH (robust mode: watertight, no leaks between adjacent triangles).
  void Commit();
  bool committed() const noexcept;
  std::size_t num_meshes() const noexcept;

  /// Closest hit of each ray. Thread-safe after Commit(); callers may run disjoint batches in
  /// parallel. Rays are processed in packets of 16 starting at index 0 of the batch.
  void Intersect(const RayBatchView& rays, const RayHitsOut& hits) const;

  /// Single-ray convenience (a 1-lane packet): returns t (+inf on a miss) and sets *label.
  float Intersect1(const Vec3f& origin, const Vec3f& dir, uint32_t* label = nullptr,
                   float tfar = std::numeric_limits<float>::infinity()) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tongs
