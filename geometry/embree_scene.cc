#include "geometry/embree_scene.h"

#include <embree3/rtcore.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>

#include "geometry/error.h"

namespace tongs {

namespace {
// The exact predicate shared with geometry/spatial_index.h (kept local so that this file does
// not depend on the index): |p - q|^2 in float, no contraction.
inline float Dist2(float px, float py, float pz, float qx, float qy, float qz) {
  const float dx = px - qx, dy = py - qy, dz = pz - qz;
  return dx * dx + dy * dy + dz * dz;
}
}  // namespace

struct EmbreeDevice::State {
  RTCDevice device = nullptr;
  std::atomic<int> last_error{0};
  mutable std::mutex mu;
  std::string last_message;
  EmbreeErrorSink sink = nullptr;
  void* sink_user = nullptr;
};

static void OnEmbreeError(void* user, RTCError code, const char* str) {
  auto* s = static_cast<EmbreeDevice::State*>(user);
  s->last_error.store(static_cast<int>(code));
  {
    std::lock_guard<std::mutex> lock(s->mu);
    s->last_message = str ? str : "";
  }
  if (s->sink) s->sink(s->sink_user, static_cast<int>(code), str ? str : "");
}

EmbreeDevice::EmbreeDevice(const std::string& config) : state_(std::make_unique<State>()) {
  state_->device = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (!state_->device)
    throw RuntimeError("embree: rtcNewDevice failed (error ", static_cast<int>(rtcGetDeviceError(nullptr)),
                       ") with config '", config, "'");
  rtcSetDeviceErrorFunction(state_->device, &OnEmbreeError, state_.get());
}

EmbreeDevice::~EmbreeDevice() {
  if (state_ && state_->device) rtcReleaseDevice(state_->device);
}

void EmbreeDevice::SetErrorSink(EmbreeErrorSink sink, void* user) {
  state_->sink = sink;
  state_->sink_user = user;
}
int EmbreeDevice::last_error() const noexcept { return state_->last_error.load(); }
std::string EmbreeDevice::last_message() const {
  std::lock_guard<std::mutex> lock(state_->mu);
  return state_->last_message;
}
void* EmbreeDevice::handle() const noexcept { return state_->device; }

struct EmbreePointScene::State {
  RTCScene scene = nullptr;
  const float *x = nullptr, *y = nullptr, *z = nullptr;
  std::size_t n = 0;
};

namespace {

void PointBounds(const RTCBoundsFunctionArguments* args) {
  const auto* s = static_cast<const EmbreePointScene::State*>(args->geometryUserPtr);
  const unsigned i = args->primID;
  RTCBounds* b = args->bounds_o;
  const float x = s->x[i], y = s->y[i], z = s->z[i];
  if (std::isfinite(x) && std::isfinite(y) && std::isfinite(z)) {
    b->lower_x = b->upper_x = x;
    b->lower_y = b->upper_y = y;
    b->lower_z = b->upper_z = z;
  } else {  // an empty box: never visited
    b->lower_x = b->lower_y = b->lower_z = std::numeric_limits<float>::infinity();
    b->upper_x = b->upper_y = b->upper_z = -std::numeric_limits<float>::infinity();
  }
}

// Points are never hit by rays (the scene only answers point queries).
void NoIntersect(const RTCIntersectFunctionNArguments*) {}
void NoOccluded(const RTCOccludedFunctionNArguments*) {}

struct QueryUser {
  const EmbreePointScene::State* s;
  float r2;
  PointVisitor visit;
  void* user;
};

bool PointQueryCallback(RTCPointQueryFunctionArguments* args) {
  const auto* q = static_cast<const QueryUser*>(args->userPtr);
  const unsigned i = args->primID;
  const float d2 = Dist2(q->s->x[i], q->s->y[i], q->s->z[i], args->query->x, args->query->y, args->query->z);
  if (d2 <= q->r2) q->visit(q->user, i, d2);
  return false;  // radius unchanged
}

}  // namespace

EmbreePointScene::EmbreePointScene(EmbreeDevice& device) : device_(device), state_(std::make_unique<State>()) {}

EmbreePointScene::~EmbreePointScene() {
  if (state_ && state_->scene) rtcReleaseScene(state_->scene);
}

void EmbreePointScene::Build(const CloudView& cloud) {
  if (state_->scene) {
    rtcReleaseScene(state_->scene);
    state_->scene = nullptr;
  }
  state_->x = cloud.x;
  state_->y = cloud.y;
  state_->z = cloud.z;
  state_->n = cloud.n;
  auto dev = static_cast<RTCDevice>(device_.handle());
  RTCScene scene = rtcNewScene(dev);
  if (!scene) throw RuntimeError("embree: rtcNewScene failed: ", device_.last_message());
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_LOW);  // rebuilt every frame
  if (cloud.n > 0) {
    RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(geom, static_cast<unsigned>(cloud.n));
    rtcSetGeometryUserData(geom, state_.get());
    rtcSetGeometryBoundsFunction(geom, &PointBounds, state_.get());
    rtcSetGeometryIntersectFunction(geom, &NoIntersect);
    rtcSetGeometryOccludedFunction(geom, &NoOccluded);
    rtcSetGeometryPointQueryFunction(geom, &PointQueryCallback);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
  }
  rtcCommitScene(scene);
  state_->scene = scene;
  if (device_.last_error() != 0 && rtcGetDeviceError(dev) != RTC_ERROR_NONE)
    throw RuntimeError("embree: scene build failed: ", device_.last_message());
}

std::size_t EmbreePointScene::size() const noexcept { return state_->n; }

void EmbreePointScene::RadiusQuery(const Vec3f& q, float r, PointVisitor visit, void* user) const {
  if (!state_->scene || state_->n == 0 || !(r >= 0.0f)) return;
  RTCPointQuery query;
  query.x = q.x();
  query.y = q.y();
  query.z = q.z();
  query.time = 0.0f;
  // Inflated a little for the traversal's own rounding; the callback applies the exact r.
  query.radius = r * (1.0f + 1e-5f) + 1e-7f;
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  QueryUser qu{state_.get(), r * r, visit, user};
  rtcPointQuery(state_->scene, &query, &context, nullptr, &qu);
}

}  // namespace tongs
