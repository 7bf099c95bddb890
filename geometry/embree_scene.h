// RAII wrappers over Embree 3 (toolchain.md "Embree 3.13.5"): a device with an error callback and
// a point scene answering exact radius queries.
//
// Why user geometry: Debian's Embree 3.13 answers rtcPointQuery on SPHERE_POINT geometry with zero
// callbacks (and rtcCollide aborts on it); on user geometry both work. Each point is one user
// primitive with a degenerate (zero-extent) box; rtcPointQuery walks the BVH with the query
// sphere and the callback applies the exact predicate SquaredDistance(p, q) <= r^2 (the one of
// geometry/spatial_index.h), so results equal the brute-force reference as sets.
//
// Embree headers stay in embree_scene.cc. Errors at build time (device creation, commit) throw
// tongs::Error(kRuntime); the device's error callback records the last error and forwards it to
// an optional sink (the engine logger). Queries never throw.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>

#include "geometry/cloud.h"
#include "geometry/types.h"

namespace tongs {

/// Receives Embree errors: (error code as Embree's RTCError value, message).
using EmbreeErrorSink = void (*)(void* user, int code, const char* message);

class EmbreeDevice {
 public:
  /// `config`: Embree's device config string ("" = defaults; e.g. "threads=2,verbose=0").
  explicit EmbreeDevice(const std::string& config = "");
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  void SetErrorSink(EmbreeErrorSink sink, void* user);
  /// Last error reported through the callback (0 = none) and its message.
  int last_error() const noexcept;
  std::string last_message() const;
  void* handle() const noexcept;  ///< the RTCDevice

  struct State;

 private:
  std::unique_ptr<State> state_;
};

/// Callback for every point within the query radius: f(user, point index, squared distance).
using PointVisitor = void (*)(void* user, uint32_t index, float d2);

/// A BVH over the points of a cloud (rebuilt per frame by Build; storage reused).
class EmbreePointScene {
 public:
  explicit EmbreePointScene(EmbreeDevice& device);
  ~EmbreePointScene();
  EmbreePointScene(const EmbreePointScene&) = delete;
  EmbreePointScene& operator=(const EmbreePointScene&) = delete;

  /// Indexes the positions of `cloud` (the arrays must outlive the scene's use; not copied).
  /// Non-finite points are never reported.
  void Build(const CloudView& cloud);
  std::size_t size() const noexcept;

  /// Calls visit(user, i, d2) for every point i with SquaredDistance(p_i, q) <= r^2 (order: BVH
  /// traversal, deterministic for one build). Thread-safe.
  void RadiusQuery(const Vec3f& q, float r, PointVisitor visit, void* user) const;

  /// Convenience for lambdas f(uint32_t index, float d2).
  template <class F>
  void ForEachInRadius(const Vec3f& q, float r, F&& f) const {
    RadiusQuery(q, r, [](void* u, uint32_t i, float d2) { (*static_cast<std::remove_reference_t<F>*>(u))(i, d2); },
                &f);
  }

  struct State;

 private:
  EmbreeDevice& device_;
  std::unique_ptr<State> state_;
};

}  // namespace tongs
