#include "sim/ray_scene.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "geometry/error.h"

namespace tongs {
namespace {

// One Embree device per process: creating a device costs milliseconds and devices are
// thread-safe, so every RayScene shares it (function-local static: thread-safe init).
RTCDevice SharedDevice() {
  static RTCDevice device = [] {
    RTCDevice d = rtcNewDevice("verbose=0");
    if (!d) throw RuntimeError("Embree device creation failed: ", static_cast<int>(rtcGetDeviceError(nullptr)));
    return d;
  }();
  return device;
}

}  // namespace

struct RayScene::Impl {
  RTCScene scene = nullptr;
  std::vector<uint32_t> label_of_geom;
  bool committed = false;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
  }
};

RayScene::RayScene() : impl_(std::make_unique<Impl>()) {
  impl_->scene = rtcNewScene(SharedDevice());
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
}
RayScene::~RayScene() = default;
RayScene::RayScene(RayScene&&) noexcept = default;
RayScene& RayScene::operator=(RayScene&&) noexcept = default;

bool RayScene::committed() const noexcept { return impl_->committed; }
std::size_t RayScene::num_meshes() const noexcept { return impl_->label_of_geom.size(); }

void RayScene::AddMesh(const TriangleMesh& mesh, const Isometry3& T, uint32_t label) {
  TONGS_CHECK(label != kNoHit, "mesh label ", label, " is reserved for misses");
  TONGS_CHECK(T.matrix().allFinite(), "mesh pose must be finite");
  for (const auto& t : mesh.triangles)
    for (uint32_t i : t)
      TONGS_CHECK(i < mesh.vertices.size(), "mesh triangle index ", i, " out of range (",
                  mesh.vertices.size(), " vertices)");
  if (mesh.empty()) return;
  RTCDevice dev = SharedDevice();
  RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                         3 * sizeof(float), mesh.vertices.size()));
  auto* ib = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                            3 * sizeof(uint32_t), mesh.triangles.size()));
  if (!vb || !ib) {
    rtcReleaseGeometry(g);
    throw RuntimeError("Embree buffer allocation failed for a mesh of ", mesh.triangles.size(), " triangles");
  }
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vec3f p = (T * mesh.vertices[i].cast<double>()).cast<float>();
    vb[3 * i] = p.x(); vb[3 * i + 1] = p.y(); vb[3 * i + 2] = p.z();
  }
  std::memcpy(ib, mesh.triangles.data(), mesh.triangles.size() * 3 * sizeof(uint32_t));
  rtcCommitGeometry(g);
  const unsigned id = rtcAttachGeometry(impl_->scene, g);
  rtcReleaseGeometry(g);
  if (impl_->label_of_geom.size() <= id) impl_->label_of_geom.resize(id + 1, kNoHit);
  impl_->label_of_geom[id] = label;
  impl_->committed = false;
}

void RayScene::Commit() {
  rtcCommitScene(impl_->scene);
  const RTCError e = rtcGetDeviceError(SharedDevice());
  if (e != RTC_ERROR_NONE) throw RuntimeError("Embree scene commit failed, error ", static_cast<int>(e));
  impl_->committed = true;
}

void RayScene::Intersect(const RayBatchView& r, const RayHitsOut& h) const {
  TONGS_DASSERT(impl_->committed);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  alignas(64) RTCRayHit16 rh;
  alignas(64) int valid[16];
  for (std::size_t b = 0; b < r.n; b += 16) {
    const std::size_t m = std::min<std::size_t>(16, r.n - b);
    for (std::size_t k = 0; k < 16; ++k) {
      const bool on = k < m;
      const std::size_t i = b + (on ? k : 0);
      valid[k] = on ? -1 : 0;
      rh.ray.org_x[k] = r.ox[i]; rh.ray.org_y[k] = r.oy[i]; rh.ray.org_z[k] = r.oz[i];
      rh.ray.dir_x[k] = r.dx[i]; rh.ray.dir_y[k] = r.dy[i]; rh.ray.dir_z[k] = r.dz[i];
      rh.ray.tnear[k] = 0.0f;
      rh.ray.tfar[k] = r.tfar ? r.tfar[i] : kInf;
      rh.ray.time[k] = 0.0f;
      rh.ray.mask[k] = 0xFFFFFFFFu;
      rh.ray.id[k] = static_cast<unsigned>(k);
      rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, impl_->scene, &ctx, &rh);
    for (std::size_t k = 0; k < m; ++k) {
      const std::size_t i = b + k;
      const unsigned g = rh.hit.geomID[k];
      if (g == RTC_INVALID_GEOMETRY_ID) {
        h.t[i] = kInf;
        h.label[i] = kNoHit;
        if (h.ngx) { h.ngx[i] = 0; h.ngy[i] = 0; h.ngz[i] = 0; }
        continue;
      }
      h.t[i] = rh.ray.tfar[k];
      h.label[i] = impl_->label_of_geom[g];
      if (h.ngx) {
        const float nx = rh.hit.Ng_x[k], ny = rh.hit.Ng_y[k], nz = rh.hit.Ng_z[k];
        const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + nz * nz);
        h.ngx[i] = nx * inv; h.ngy[i] = ny * inv; h.ngz[i] = nz * inv;
      }
    }
  }
}

float RayScene::Intersect1(const Vec3f& o, const Vec3f& d, uint32_t* label, float tfar) const {
  float t;
  uint32_t l;
  const RayBatchView rays{&o.x(), &o.y(), &o.z(), &d.x(), &d.y(), &d.z(), &tfar, 1};
  Intersect(rays, RayHitsOut{&t, &l, nullptr, nullptr, nullptr});
  if (label) *label = l;
  return t;
}

}  // namespace tongs
