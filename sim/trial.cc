#include "sim/trial.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <sstream>
#include <unordered_map>

#include "geometry/error.h"
#include "sim/datagen.h"
#include "sim/mesh_io.h"
#include "sim/mujoco_load.h"
#include "sim/ray_scene.h"

namespace tongs {

void TrialConfig::Validate(std::string_view p) const {
  auto finite_pos = [](double v) { return std::isfinite(v) && v > 0; };
  TONGS_CHECK(std::isfinite(pregrasp_offset_m) && pregrasp_offset_m >= 0, p,
              "pregrasp_offset_m must be >= 0, got ", pregrasp_offset_m);
  TONGS_CHECK(finite_pos(grip_force_n), p, "grip_force_n must be > 0, got ", grip_force_n);
  TONGS_CHECK(finite_pos(finger_friction), p, "finger_friction must be > 0, got ", finger_friction);
  TONGS_CHECK(collision_tolerance_m >= 0 && collision_tolerance_m < 0.01, p,
              "collision_tolerance_m must be in [0, 0.01), got ", collision_tolerance_m);
  TONGS_CHECK(finite_pos(close_time_s), p, "close_time_s must be > 0, got ", close_time_s);
  TONGS_CHECK(std::isfinite(lift_height_m) && lift_height_m >= 0, p, "lift_height_m must be >= 0, got ", lift_height_m);
  TONGS_CHECK(finite_pos(lift_speed_m_s), p, "lift_speed_m_s must be > 0, got ", lift_speed_m_s);
  TONGS_CHECK(std::isfinite(shake_amplitude_m) && shake_amplitude_m >= 0, p,
              "shake_amplitude_m must be >= 0, got ", shake_amplitude_m);
  TONGS_CHECK(finite_pos(shake_frequency_hz), p, "shake_frequency_hz must be > 0, got ", shake_frequency_hz);
  TONGS_CHECK(std::isfinite(shake_time_s) && shake_time_s >= 0, p, "shake_time_s must be >= 0, got ", shake_time_s);
  TONGS_CHECK(std::isfinite(min_lift_m) && min_lift_m >= 0, p, "min_lift_m must be >= 0, got ", min_lift_m);
  TONGS_CHECK(vgn_min_width_fraction >= 0 && vgn_min_width_fraction < 1, p,
              "vgn_min_width_fraction must be in [0, 1), got ", vgn_min_width_fraction);
  TONGS_CHECK(finite_pos(label_spacing_m), p, "label_spacing_m must be > 0, got ", label_spacing_m);
  antipodal.Validate(std::string(p) + "antipodal.");
  physics.Validate(std::string(p) + "physics.");
}

namespace {

// ---------------------------------------------------------------------------------------------
// Hand boxes and exact box / triangle-mesh intersection

struct Box3 {
  Vec3 lo, hi;  // hand frame [m], closed intervals
};

// The physical hand (trial.h): two fingers open at the maximal aperture from the palm (x = 0) to
// the fingertips, the full height 2 h, and the palm plate behind them. `back_m` extends every box
// backwards along -x: the volume the hand sweeps from the pre-grasp pose to the grasp.
std::array<Box3, 3> HandBoxes(const HandGeometry& hand, double finger_length_m, double back_m = 0) {
  const double a2 = 0.5 * hand.max_aperture_m(), fw = hand.finger_width_m, h = hand.height_m;
  const double L = finger_length_m;
  return {{{Vec3(-back_m, -a2 - fw, -h), Vec3(L, -a2, h)},
           {Vec3(-back_m, a2, -h), Vec3(L, a2 + fw, h)},
           {Vec3(-hand.palm_thickness_m - back_m, -a2 - fw, -h), Vec3(0, a2 + fw, h)}}};
}

// The boxes shrunk by `tol` on every face: the collision test ignores intersections shallower
// than the tolerance (TrialConfig::collision_tolerance_m).
std::array<Box3, 3> Shrunk(std::array<Box3, 3> boxes, double tol) {
  for (Box3& b : boxes) {
    const Vec3 half = 0.5 * (b.hi - b.lo);
    const Vec3 t = Vec3::Constant(tol).cwiseMin(0.45 * half);  // never empty
    b.lo += t;
    b.hi -= t;
  }
  return boxes;
}

Aabb BaseBounds(const std::array<Box3, 3>& boxes, const Isometry3& T_base_hand) {
  Aabb b;
  for (const Box3& box : boxes)
    for (int k = 0; k < 8; ++k)
      b.Extend(T_base_hand * Vec3(k & 1 ? box.hi[0] : box.lo[0], k & 2 ? box.hi[1] : box.lo[1],
                                  k & 4 ? box.hi[2] : box.lo[2]));
  return b;
}

bool Overlap(const Aabb& a, const Aabb& b, double margin = 0) {
  return !a.empty() && !b.empty() && (a.min.array() - margin <= b.max.array()).all() &&
         (b.min.array() - margin <= a.max.array()).all();
}

uint32_t Outcode(const Vec3& p, const Box3& b) {
  uint32_t c = 0;
  for (int k = 0; k < 3; ++k) {
    if (p[k] < b.lo[k]) c |= 1u << (2 * k);
    if (p[k] > b.hi[k]) c |= 2u << (2 * k);
  }
  return c;
}

// Segment p + s (q - p), s in [0, 1], against the closed box (slab test).
bool SegmentHitsBox(const Vec3& p, const Vec3& q, const Box3& b) {
  double s0 = 0, s1 = 1;
  const Vec3 d = q - p;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-300) {
      if (p[k] < b.lo[k] || p[k] > b.hi[k]) return false;
      continue;
    }
    double ta = (b.lo[k] - p[k]) / d[k], tb = (b.hi[k] - p[k]) / d[k];
    if (ta > tb) std::swap(ta, tb);
    s0 = std::max(s0, ta);
    s1 = std::min(s1, tb);
    if (s0 > s1) return false;
  }
  return true;
}

// Mesh side of the test: a vertex inside a box (an object wholly inside is caught here) or a
// triangle edge crossing a box. Edges whose end points share an outside half space of the box
// (Cohen-Sutherland outcodes) are rejected without the slab test.
bool MeshEdgesHitBoxes(const TriangleMesh& mesh, const Isometry3& T_hand_mesh, const std::array<Box3, 3>& boxes,
                       std::vector<Vec3>& p_hand, std::vector<uint32_t>& codes) {
  const std::size_t n = mesh.vertices.size();
  p_hand.resize(n);
  codes.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    p_hand[i] = T_hand_mesh * mesh.vertices[i].cast<double>();
    for (int b = 0; b < 3; ++b) {
      codes[3 * i + b] = Outcode(p_hand[i], boxes[b]);
      if (codes[3 * i + b] == 0) return true;
    }
  }
  for (const auto& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) {
      const uint32_t i = t[e], j = t[(e + 1) % 3];
      for (int b = 0; b < 3; ++b)
        if ((codes[3 * i + b] & codes[3 * j + b]) == 0 && SegmentHitsBox(p_hand[i], p_hand[j], boxes[b])) return true;
    }
  return false;
}

// Every label hit along origin + s dir, s in [0, len] (|dir| = 1): closest hits, restarted just
// past each one. `count` (may be null) gets the number of crossings per label.
void AllHits(const RayScene& rs, Vec3 origin, const Vec3& dir, double len, std::vector<uint8_t>& hit_label,
             std::vector<uint32_t>* count) {
  constexpr double kStep = 1e-6;  // restart past a hit [m]: well above float resolution at 1 m
  for (int guard = 0; guard < 1024 && len > 0; ++guard) {
    uint32_t label = kNoHit;
    const float t = rs.Intersect1(origin.cast<float>(), dir.cast<float>(), &label, static_cast<float>(len));
    if (!std::isfinite(t) || label == kNoHit) return;
    if (label < hit_label.size()) {
      hit_label[label] = 1;
      if (count) ++(*count)[label];
    }
    const double adv = static_cast<double>(t) + kStep;
    origin += adv * dir;
    len -= adv;
  }
}

// Box side of the test, through Embree: the 12 box edges as rays (a triangle pierced by a box
// edge), and a parity ray from each box centre (a box wholly inside a closed mesh).
void BoxEdgesHitMeshes(const RayScene& rs, const std::array<Box3, 3>& boxes, const Isometry3& T_base_hand,
                       std::vector<uint8_t>& hit_label) {
  std::vector<uint32_t> count(hit_label.size());
  std::vector<uint8_t> crossed(hit_label.size());
  for (const Box3& b : boxes) {
    for (int axis = 0; axis < 3; ++axis) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (int k = 0; k < 4; ++k) {
        Vec3 p0;
        p0[axis] = b.lo[axis];
        p0[u] = k & 1 ? b.hi[u] : b.lo[u];
        p0[v] = k & 2 ? b.hi[v] : b.lo[v];
        const double len = b.hi[axis] - b.lo[axis];
        AllHits(rs, T_base_hand * p0, T_base_hand.linear().col(axis), len, hit_label, nullptr);
      }
    }
    std::fill(count.begin(), count.end(), 0u);
    std::fill(crossed.begin(), crossed.end(), uint8_t{0});
    const Vec3 dir = Vec3(0.5377, 0.4219, 0.7301).normalized();  // off any axis or mesh symmetry
    AllHits(rs, T_base_hand * (0.5 * (b.lo + b.hi)), dir, 1e3, crossed, &count);
    for (std::size_t l = 0; l < count.size(); ++l)
      if (count[l] % 2 == 1) hit_label[l] = 1;
  }
}

// Objects whose base-frame bounds overlap `region` (+ margin).
std::vector<int> ObjectsNear(const Scene& scene, const std::vector<Aabb>& bounds, const Aabb& region, double margin) {
  std::vector<int> out;
  for (std::size_t i = 0; i < scene.objects.size(); ++i)
    if (Overlap(bounds[i], region, margin)) out.push_back(static_cast<int>(i));
  return out;
}

std::vector<Aabb> ObjectBounds(const Scene& scene) {
  std::vector<Aabb> b;
  b.reserve(scene.objects.size());
  for (const SceneObject& o : scene.objects) b.push_back(Bounds(o.mesh, o.T_base_object));
  return b;
}

// Collision of the boxes at T_base_hand against the objects listed in `near` (the RayScene holds
// those objects, labelled ObjectLabel(k) for their position k in `near`, and the table).
int BoxesCollide(const Scene& scene, const TriangleMesh& table, const std::vector<int>& near, const RayScene& rs,
                 const std::array<Box3, 3>& boxes, const Isometry3& T_base_hand) {
  std::vector<uint8_t> hit_label(near.size() + 1, 0);
  BoxEdgesHitMeshes(rs, boxes, T_base_hand, hit_label);
  std::vector<Vec3> p_hand;
  std::vector<uint32_t> codes;
  const Isometry3 T_hand_base = T_base_hand.inverse();
  for (std::size_t k = 0; k < near.size(); ++k) {
    if (hit_label[ObjectLabel(k)]) return near[k];
    const SceneObject& o = scene.objects[static_cast<std::size_t>(near[k])];
    if (MeshEdgesHitBoxes(o.mesh, T_hand_base * o.T_base_object, boxes, p_hand, codes)) return near[k];
  }
  if (hit_label[kTableLabel] || MeshEdgesHitBoxes(table, T_hand_base, boxes, p_hand, codes)) return -1;
  return -2;
}

RayScene NearRayScene(const Scene& scene, const TriangleMesh& table, const std::vector<int>& near) {
  RayScene rs;
  rs.AddMesh(table, Isometry3::Identity(), kTableLabel);
  for (std::size_t k = 0; k < near.size(); ++k) {
    const SceneObject& o = scene.objects[static_cast<std::size_t>(near[k])];
    rs.AddMesh(o.mesh, o.T_base_object, ObjectLabel(k));
  }
  rs.Commit();
  return rs;
}

void CheckGrasp(const HandGeometry& hand, const TrialGrasp& grasp) {
  hand.Validate("hand.");
  TONGS_CHECK(std::isfinite(grasp.finger_length_m) && grasp.finger_length_m > 0,
              "trial: finger_length_m must be > 0, got ", grasp.finger_length_m);
  const Mat3 R = grasp.T_base_hand.linear();
  TONGS_CHECK(grasp.T_base_hand.matrix().allFinite(), "trial: T_base_hand must be finite");
  TONGS_CHECK((R.transpose() * R - Mat3::Identity()).norm() < 1e-6 && R.determinant() > 0,
              "trial: T_base_hand.linear() must be a rotation");
}

// ---------------------------------------------------------------------------------------------
// Convex hulls, computed once per distinct mesh

struct Hull {
  std::vector<Vec3f> vertices;  // object frame [m]; MuJoCo rebuilds the faces (qhull)
};

// The hull vertices that are extreme along kHullDirections fixed directions (a Fibonacci
// sphere): an inner approximation of the hull with at most that many vertices. YCB hulls have
// 400-3700 vertices; MuJoCo's compile (qhull, inertia) and every support-function query scale
// with the count. For a 3 cm sphere-like hull the approximation sinks < 0.5 mm; box corners and
// thin edges are kept (they are extreme along some direction).
constexpr int kHullDirections = 200;
std::vector<Vec3f> ExtremeVertices(const std::vector<Vec3f>& v) {
  if (v.size() <= static_cast<std::size_t>(kHullDirections)) return v;
  std::vector<uint8_t> keep(v.size(), 0);
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int k = 0; k < kHullDirections; ++k) {
    const double z = 1.0 - (2.0 * k + 1.0) / kHullDirections, r = std::sqrt(1.0 - z * z);
    const Vec3f d(static_cast<float>(r * std::cos(golden * k)), static_cast<float>(r * std::sin(golden * k)),
                  static_cast<float>(z));
    std::size_t best = 0;
    float best_dot = -std::numeric_limits<float>::infinity();
    for (std::size_t i = 0; i < v.size(); ++i) {
      const float dot = d.dot(v[i]);
      if (dot > best_dot) { best_dot = dot; best = i; }
    }
    keep[best] = 1;
  }
  std::vector<Vec3f> out;
  for (std::size_t i = 0; i < v.size(); ++i)
    if (keep[i]) out.push_back(v[i]);
  return out;
}

uint64_t MeshHash(const TriangleMesh& mesh) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a over the vertex and index bytes
  auto mix = [&h](const void* data, std::size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) h = (h ^ p[i]) * 1099511628211ull;
  };
  const std::size_t nv = mesh.vertices.size(), nt = mesh.triangles.size();
  mix(&nv, sizeof(nv));
  mix(&nt, sizeof(nt));
  for (const Vec3f& v : mesh.vertices) mix(v.data(), 3 * sizeof(float));
  mix(mesh.triangles.data(), nt * sizeof(mesh.triangles[0]));
  return h;
}

// Loads an MJCF string (plus optional VFS files) under the process-wide MuJoCo load mutex.
mjModel* LoadModel(const std::string& xml, const std::vector<std::pair<std::string, std::string>>& files) {
  return sim_internal::LoadMjcf(xml, files, "the trial model");
}

// MuJoCo's own hull (qhull, the shape its mesh geoms collide as), read back from the compiled
// convex graph: graph = {numvert, numface, vert_edgeadr[numvert], vert_globalid[numvert],
// edge_localid[numvert + 3 numface], face_globalid[3 numface]}. Vertices return to the object
// frame through the geom's pose (MuJoCo recentres and rotates a mesh to its inertial frame).
Hull ComputeHull(const TriangleMesh& mesh) {
  const std::string xml =
      "<mujoco><compiler autolimits=\"true\"/><asset><mesh name=\"m\" file=\"m.stl\"/></asset><worldbody>"
      "<body><geom name=\"g\" type=\"mesh\" mesh=\"m\"/></body></worldbody></mujoco>";
  mjModel* m = LoadModel(xml, {{"m.stl", EncodeBinaryStl(mesh)}});
  Hull hull;
  const int g = mj_name2id(m, mjOBJ_GEOM, "g");
  Isometry3 T_body_geom = Isometry3::Identity();
  const mjtNum* q = m->geom_quat + 4 * g;
  T_body_geom.linear() = Quat(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  T_body_geom.translation() = Vec3(m->geom_pos[3 * g], m->geom_pos[3 * g + 1], m->geom_pos[3 * g + 2]);
  const int mesh_id = m->geom_dataid[g];
  const float* vert = m->mesh_vert + 3 * m->mesh_vertadr[mesh_id];
  const int adr = m->mesh_graphadr[mesh_id];
  auto vertex = [&](int i) {
    return (T_body_geom * Vec3(vert[3 * i], vert[3 * i + 1], vert[3 * i + 2])).cast<float>().eval();
  };
  if (adr >= 0) {
    const int* graph = m->mesh_graph + adr;
    const int nv = graph[0];
    const int* globalid = graph + 2 + nv;
    for (int i = 0; i < nv; ++i) hull.vertices.push_back(vertex(globalid[i]));
  }
  if (hull.vertices.size() < 4) hull.vertices = mesh.vertices;  // no convex graph (degenerate mesh)
  hull.vertices = ExtremeVertices(hull.vertices);
  mj_deleteModel(m);
  return hull;
}

// Hull building dominated a trial (MuJoCo's compile of 8 full 16k-face YCB meshes: 0.12 s): every
// distinct mesh is hulled once per process and the trial model gets only the decimated hull
// vertices (compile ~0.01-0.03 s). Scenes scale their meshes, so the key is the mesh content.
std::shared_ptr<const Hull> CachedHull(const TriangleMesh& mesh) {
  static std::mutex mutex;
  static std::unordered_map<uint64_t, std::shared_ptr<const Hull>> cache;
  const uint64_t key = MeshHash(mesh);
  {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
  }
  auto hull = std::make_shared<const Hull>(ComputeHull(mesh));
  std::lock_guard<std::mutex> lock(mutex);
  if (cache.size() >= 4096) cache.clear();  // bound the memory of very long runs
  return cache.emplace(key, hull).first->second;
}

// ---------------------------------------------------------------------------------------------
// The trial world: objects (free hull bodies near the hand, static hulls elsewhere), the table
// plane, and the hand.
//
// The hand body carries three slide joints along its own axes with a large armature and is driven
// kinematically: before every step its joint positions and velocities are set to the planned
// trajectory. (A mocap body would move without a velocity, so finger friction would see a
// stationary finger and let a lifted object slide out; the armature makes contact reactions on
// the hand negligible.) Each finger is a box on a slide joint along the closing axis, pushed by a
// motor of constant force grip_force_n; joint damping caps the free closing speed at
// kCloseSpeed so the fingers do not slam into the object.

constexpr double kHandArmature = 1000.0;  // [kg] effective inertia of the driven hand joints
constexpr double kCloseSpeed = 0.2;       // [m/s] free closing speed of one finger
constexpr double kFingerMass = 0.05;      // [kg]
constexpr double kPalmMass = 0.5;         // [kg]
// Reflected inertia of a finger's drive [kg]. Without it a 50 g finger against the stiff pad
// contact below chatters (the opening swings +-1.4 mm, the fingers never come to rest, and a
// 125 g cube lags 1.3 cm behind the lift); measured on the tests' 5 cm cube: 0.3 kg stops the
// chatter, closing settles in 0.17 s, and a 125 g or 1 kg cube slips < 1 mm through lift and
// shake (1 kg: 0.5 and 1 kg armature let it slip 6 mm).
constexpr double kFingerArmature = 0.3;
// Finger pads: the finger geoms take priority in their contacts (their friction, solref and solimp
// apply unmixed). MuJoCo's defaults (time constant 0.02 s, impedance 0.9-0.95) let a 40 N grip
// sink 12 mm into a 5 cm cube and a 1 kg cube creep out of a 40 N grip within a second; with a
// 4 ms time constant (2 timesteps) and impedance 0.99-0.999 the pads sink < 0.1 mm (with the
// finger armature below).
constexpr const char* kFingerSolref = "0.004 1";
constexpr const char* kFingerSolimp = "0.99 0.999 0.001";

class TrialWorld {
 public:
  TrialWorld(const Scene& scene, const std::vector<uint8_t>& is_free, const HandGeometry& hand, double finger_length_m,
             const Isometry3& T_base_hand0, const TrialConfig& cfg)
      : scene_(scene) {
    const std::size_t n = scene.objects.size();
    std::vector<std::shared_ptr<const Hull>> hulls(n);
    for (std::size_t i = 0; i < n; ++i) hulls[i] = CachedHull(scene.objects[i].mesh);
    const PhysicsConfig& pc = cfg.physics;
    std::ostringstream x;
    x.precision(17);
    // Contacts as in sim/physics.cc: condim 6, elliptic cones, impratio 10 (settled piles stay put).
    x << "<mujoco model=\"trial\">\n<compiler autolimits=\"true\" angle=\"radian\"/>\n"
      << "<option timestep=\"" << pc.timestep_s << "\" gravity=\"0 0 -9.81\" cone=\"elliptic\" impratio=\"10\"/>\n"
      << "<default><geom condim=\"6\" friction=\"" << pc.friction << " " << pc.torsional_friction << " "
      << pc.rolling_friction << "\"/></default>\n<asset>\n";
    for (std::size_t i = 0; i < n; ++i) {
      x << "<mesh name=\"m" << i << "\" vertex=\"";
      for (const Vec3f& v : hulls[i]->vertices) x << v.x() << " " << v.y() << " " << v.z() << " ";
      x << "\"/>\n";
    }
    x << "</asset>\n<worldbody>\n<geom name=\"table\" type=\"plane\" size=\"" << scene.table.size_x_m / 2 + 1 << " "
      << scene.table.size_y_m / 2 + 1 << " 0.1\"/>\n";
    for (std::size_t i = 0; i < n; ++i) {
      const Isometry3& T = scene.objects[i].T_base_object;
      const Quat q(T.linear());
      x << "<body name=\"o" << i << "\" pos=\"" << T.translation().x() << " " << T.translation().y() << " "
        << T.translation().z() << "\" quat=\"" << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << "\">";
      if (is_free[i]) x << "<freejoint/>";
      // Mass from the true mesh volume (as the settled scene had), not the hull's.
      const double volume = SignedVolume(scene.objects[i].mesh);
      x << "<geom name=\"g" << i << "\" type=\"mesh\" mesh=\"m" << i << "\" ";
      if (volume > 1e-9)
        x << "mass=\"" << volume * pc.density_kg_m3 << "\"";
      else
        x << "density=\"" << pc.density_kg_m3 << "\"";
      x << "/></body>\n";
    }
    const double a2 = 0.5 * hand.max_aperture_m(), fw = hand.finger_width_m, h = hand.height_m;
    const double L = finger_length_m, pt = hand.palm_thickness_m;
    const Quat qh(T_base_hand0.linear());
    const double damping = cfg.grip_force_n / kCloseSpeed;
    x << "<body name=\"hand\" pos=\"" << T_base_hand0.translation().x() << " " << T_base_hand0.translation().y() << " "
      << T_base_hand0.translation().z() << "\" quat=\"" << qh.w() << " " << qh.x() << " " << qh.y() << " " << qh.z()
      << "\">\n";
    for (const char* ax : {"1 0 0", "0 1 0", "0 0 1"})
      x << "<joint type=\"slide\" axis=\"" << ax << "\" armature=\"" << kHandArmature << "\"/>\n";
    x << "<geom name=\"palm\" type=\"box\" pos=\"" << -pt / 2 << " 0 0\" size=\"" << pt / 2 << " " << a2 + fw << " "
      << h << "\" mass=\"" << kPalmMass << "\"/>\n";
    const char* side[2] = {"l", "r"};
    for (int s = 0; s < 2; ++s) {
      const double sign = s == 0 ? -1.0 : 1.0;  // left finger at -y closes along +y
      x << "<body name=\"f" << side[s] << "\"><joint name=\"j" << side[s] << "\" type=\"slide\" axis=\"0 " << -sign
        << " 0\" range=\"0 " << a2 << "\" damping=\"" << damping << "\" armature=\"" << kFingerArmature << "\"/>"
        << "<geom name=\"finger_" << side[s] << "\" type=\"box\" pos=\"" << L / 2 << " " << sign * (a2 + fw / 2)
        << " 0\" size=\"" << L / 2 << " " << fw / 2 << " " << h << "\" mass=\"" << kFingerMass
        << "\" priority=\"1\" solref=\"" << kFingerSolref << "\" solimp=\"" << kFingerSolimp << "\" friction=\""
        << cfg.finger_friction << " " << pc.torsional_friction << " " << pc.rolling_friction << "\"/></body>\n";
    }
    x << "</body>\n</worldbody>\n<contact><exclude body1=\"fl\" body2=\"fr\"/></contact>\n<actuator>\n"
      << "<motor joint=\"jl\" gear=\"" << cfg.grip_force_n << "\" ctrlrange=\"-1 1\"/>\n"
      << "<motor joint=\"jr\" gear=\"" << cfg.grip_force_n << "\" ctrlrange=\"-1 1\"/>\n</actuator>\n</mujoco>\n";

    m_ = LoadModel(x.str(), {});
    d_ = mj_makeData(m_);
    if (!d_) {
      mj_deleteModel(m_);
      throw RuntimeError("MuJoCo: mj_makeData failed");
    }
    geom_object_.assign(static_cast<std::size_t>(m_->ngeom), -1);
    for (std::size_t i = 0; i < n; ++i) {
      const int b = mj_name2id(m_, mjOBJ_BODY, ("o" + std::to_string(i)).c_str());
      const int g = mj_name2id(m_, mjOBJ_GEOM, ("g" + std::to_string(i)).c_str());
      body_.push_back(b);
      geom_object_[static_cast<std::size_t>(g)] = static_cast<int>(i);
      qpos_adr_.push_back(is_free[i] ? m_->jnt_qposadr[m_->body_jntadr[b]] : -1);
    }
    finger_geom_[0] = mj_name2id(m_, mjOBJ_GEOM, "finger_l");
    finger_geom_[1] = mj_name2id(m_, mjOBJ_GEOM, "finger_r");
    palm_geom_ = mj_name2id(m_, mjOBJ_GEOM, "palm");
    const int hand_body = mj_name2id(m_, mjOBJ_BODY, "hand");
    hand_qpos_ = m_->jnt_qposadr[m_->body_jntadr[hand_body]];
    hand_dof_ = m_->jnt_dofadr[m_->body_jntadr[hand_body]];
    for (int s = 0; s < 2; ++s) {
      const int j = mj_name2id(m_, mjOBJ_JOINT, s == 0 ? "jl" : "jr");
      finger_qpos_[s] = m_->jnt_qposadr[j];
      finger_dof_[s] = m_->jnt_dofadr[j];
    }
    max_aperture_m_ = hand.max_aperture_m();
    mj_forward(m_, d_);
    // T_body_object = T_base_body^-1 * T_base_object at the known initial poses (physics.cc).
    for (std::size_t i = 0; i < n; ++i) {
      const int b = body_[i];
      T_body_object_.push_back(Pose(d_->xpos + 3 * b, d_->xquat + 4 * b).inverse() * scene.objects[i].T_base_object);
      z0_.push_back(scene.objects[i].T_base_object.translation().z());
    }
  }
  ~TrialWorld() {
    if (d_) mj_deleteData(d_);
    if (m_) mj_deleteModel(m_);
  }
  TrialWorld(const TrialWorld&) = delete;
  TrialWorld& operator=(const TrialWorld&) = delete;

  static Isometry3 Pose(const mjtNum* pos, const mjtNum* quat_wxyz) {
    Isometry3 T = Isometry3::Identity();
    T.linear() = Quat(quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]).normalized().toRotationMatrix();
    T.translation() = Vec3(pos[0], pos[1], pos[2]);
    return T;
  }

  double time_s() const { return d_->time; }
  double dt() const { return m_->opt.timestep; }
  /// Hand displacement from its initial pose, in the initial hand frame [m].
  const Vec3& hand_offset() const { return offset_; }
  void SetHandOffset(const Vec3& offset) { offset_ = offset; velocity_.setZero(); ApplyHand(); mj_forward(m_, d_); }
  void SetGrip(double ctrl) { d_->ctrl[0] = ctrl; d_->ctrl[1] = ctrl; }

  /// One step with the hand moving at `velocity` (hand frame) from its current offset.
  /// Returns false if the simulation diverged.
  bool Step(const Vec3& velocity) {
    velocity_ = velocity;
    ApplyHand();
    mj_step(m_, d_);
    offset_ += velocity * dt();
    if (d_->warning[mjWARN_BADQACC].number > 0) return false;
    for (int i = 0; i < m_->nq; ++i)
      if (!std::isfinite(d_->qpos[i])) return false;
    return true;
  }
  /// Moves the hand by `delta` (hand frame) at `speed`; false if unstable. Stops early (returning
  /// true) when `stop` returns true, checked every `check_every_m` of travel.
  template <class Stop>
  bool Move(const Vec3& delta, double speed, Stop&& stop, double check_every_m) {
    const double len = delta.norm();
    if (len <= 0) return true;
    const int steps = std::max(1, static_cast<int>(std::ceil(len / (speed * dt()))));
    const Vec3 target = offset_ + delta;
    const Vec3 v = delta / (steps * dt());
    const int check = std::max(1, static_cast<int>(std::round(check_every_m / (speed * dt()))));
    for (int s = 0; s < steps; ++s) {
      if (!Step(v)) return false;
      if ((s + 1) % check == 0 && stop()) return true;
    }
    offset_ = target;
    return true;
  }
  bool Move(const Vec3& delta, double speed) {
    return Move(delta, speed, [] { return false; }, 1e9);
  }
  /// Holds the hand still while the fingers close (ctrl +1) for at most max_s; stops when both
  /// fingers have been still for 10 steps. False if unstable.
  bool Close(double max_s) {
    SetGrip(1.0);
    int still = 0;
    const double t0 = time_s();
    while (time_s() - t0 < max_s) {
      if (!Step(Vec3::Zero())) return false;
      const bool slow = std::abs(d_->qvel[finger_dof_[0]]) < 2e-3 && std::abs(d_->qvel[finger_dof_[1]]) < 2e-3;
      still = slow && time_s() - t0 > 0.02 ? still + 1 : 0;
      if (still >= 10) break;
    }
    return true;
  }
  /// Inner-face distance of the fingers [m].
  double width_m() const {
    return std::max(0.0, max_aperture_m_ - d_->qpos[finger_qpos_[0]] - d_->qpos[finger_qpos_[1]]);
  }
  /// Per object: bit 0 touches the left finger, bit 1 the right one (refreshes contacts).
  std::vector<uint8_t> FingerContacts() {
    mj_forward(m_, d_);
    std::vector<uint8_t> touch(scene_.objects.size(), 0);
    for (int c = 0; c < d_->ncon; ++c) {
      const mjContact& con = d_->contact[c];
      if (con.dist > 1e-3) continue;
      for (int s = 0; s < 2; ++s) {
        int other = -1;
        if (con.geom1 == finger_geom_[s]) other = con.geom2;
        if (con.geom2 == finger_geom_[s]) other = con.geom1;
        const int object = other >= 0 ? geom_object_[static_cast<std::size_t>(other)] : -1;
        if (object >= 0) touch[static_cast<std::size_t>(object)] |= static_cast<uint8_t>(1 << s);
      }
    }
    return touch;
  }
  /// True if a hand geom touches anything (objects or table) at the current state.
  bool HandTouches() {
    mj_forward(m_, d_);
    for (int c = 0; c < d_->ncon; ++c) {
      const mjContact& con = d_->contact[c];
      if (con.dist > 0) continue;
      for (int g : {con.geom1, con.geom2})
        if (g == finger_geom_[0] || g == finger_geom_[1] || g == palm_geom_) return true;
    }
    return false;
  }
  Isometry3 ObjectPose(std::size_t i) const {
    if (qpos_adr_[i] < 0) return scene_.objects[i].T_base_object;
    const mjtNum* q = d_->qpos + qpos_adr_[i];
    return Pose(q, q + 3) * T_body_object_[i];
  }
  double Rise(std::size_t i) const { return ObjectPose(i).translation().z() - z0_[i]; }

 private:
  void ApplyHand() {
    for (int k = 0; k < 3; ++k) {
      d_->qpos[hand_qpos_ + k] = offset_[k];
      d_->qvel[hand_dof_ + k] = velocity_[k];
    }
  }

  const Scene& scene_;
  mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  std::vector<int> body_, qpos_adr_, geom_object_;
  std::vector<Isometry3> T_body_object_;
  std::vector<double> z0_;
  int palm_geom_ = -1;
  int finger_geom_[2] = {-1, -1}, finger_qpos_[2] = {0, 0}, finger_dof_[2] = {0, 0};
  int hand_qpos_ = 0, hand_dof_ = 0;
  double max_aperture_m_ = 0;
  Vec3 offset_ = Vec3::Zero(), velocity_ = Vec3::Zero();
};

std::string ObjectName(const Scene& scene, int i) {
  if (i < 0) return "the table";
  std::string s = "object ";
  s.append(std::to_string(i));
  if (!scene.objects[static_cast<std::size_t>(i)].name.empty()) {
    s.append(" (");
    s.append(scene.objects[static_cast<std::size_t>(i)].name);
    s.append(")");
  }
  return s;
}

// GPD's analytic label (SPEC (f), sim/datagen.h LabelHand) against the full surfaces of the
// objects near the hand (the others cannot reach its boxes or closing region).
void AnalyticLabel(const Scene& scene, const std::vector<int>& near, const HandGeometry& hand, const TrialGrasp& grasp,
                   const TrialConfig& cfg, TrialResult& r) {
  Scene sub;
  sub.table = scene.table;
  for (int i : near) sub.objects.push_back(scene.objects[static_cast<std::size_t>(i)]);
  const LabelCloud cloud = SampleSceneSurfaces(sub, cfg.label_spacing_m, /*seed=*/0x7121a1u);
  const GroundTruthLabel g = LabelHand(cloud, {}, grasp.T_base_hand.linear(), grasp.T_base_hand.translation(), 0.0,
                                       grasp.finger_length_m, 0.0, hand, cfg.antipodal);
  r.analytic = g.antipodal;
  r.analytic_collides = g.collides;
  r.analytic_object = g.object >= 0 ? near[static_cast<std::size_t>(g.object)] : -1;
}

}  // namespace

int HandCollision(const Scene& scene, const HandGeometry& hand, const TrialGrasp& grasp, double tolerance_m) {
  CheckGrasp(hand, grasp);
  TONGS_CHECK(tolerance_m >= 0 && tolerance_m < 0.01, "trial: collision tolerance must be in [0, 0.01) m, got ",
              tolerance_m);
  const auto boxes = Shrunk(HandBoxes(hand, grasp.finger_length_m), tolerance_m);
  const std::vector<Aabb> bounds = ObjectBounds(scene);
  const std::vector<int> near = ObjectsNear(scene, bounds, BaseBounds(boxes, grasp.T_base_hand), 1e-6);
  const TriangleMesh table = scene.TableMesh();
  const RayScene rs = NearRayScene(scene, table, near);
  return BoxesCollide(scene, table, near, rs, boxes, grasp.T_base_hand);
}

// Execution (kTongs), in simulated time:
//   approach  pre-grasp -> grasp along the approach at lift_speed_m_s, fingers held open. When the
//             volume the hand sweeps on the way is free of every mesh (checked exactly, like the
//             poses), the approach cannot touch anything and the hand starts at the grasp pose.
//   close     both finger motors push with grip_force_n for up to close_time_s, ending early once
//             both fingers have been still (< 2 mm/s) for 10 steps.
//   decide 1  kEmpty if no object touches both fingers and the fingers closed to < 2 mm.
//   lift      lift_height_m along +z of the base frame at lift_speed_m_s.
//   shake     along the hand axis (z of the hand frame), d(t) = A sin(2 pi f t) for shake_time_s:
//             a translation, so the grip must carry the inertial load across the contact normal
//             (top-down grasps: sideways; side grasps: up and down against gravity).
//   decide 2  held = objects touching both fingers that rose >= min_lift_m; kSuccess if any,
//             else kSlipped.
// kVgn (eval-protocols.md §1.1): approach in 2 mm steps, stopping at the first contact of a
// hand geom; close; retreat lift_height_m (+z for side grasps, back along the approach
// otherwise); held = objects touching a finger, kSuccess if any and the opening >
// vgn_min_width_fraction x max aperture.
TrialResult RunTrial(const Scene& scene, const HandGeometry& hand, const TrialGrasp& grasp, const TrialConfig& config) {
  config.Validate("trial.");
  CheckGrasp(hand, grasp);
  TrialResult r;
  const std::size_t n = scene.objects.size();
  r.T_base_objects_after.reserve(n);
  for (const SceneObject& o : scene.objects) r.T_base_objects_after.push_back(o.T_base_object);

  const Isometry3& T_grasp = grasp.T_base_hand;
  const Vec3 approach = T_grasp.linear().col(0);
  Isometry3 T_pre = T_grasp;
  T_pre.translation() -= config.pregrasp_offset_m * approach;
  const double L = grasp.finger_length_m;
  const auto boxes = HandBoxes(hand, L);
  const auto swept = HandBoxes(hand, L, config.pregrasp_offset_m);  // pre-grasp to grasp, grasp frame

  // 1. Collision on the full meshes, against the objects that can reach the hand's boxes.
  const std::vector<Aabb> bounds = ObjectBounds(scene);
  const Aabb swept_bounds = BaseBounds(swept, T_grasp);
  const std::vector<int> near = ObjectsNear(scene, bounds, swept_bounds, 1e-6);
  const TriangleMesh table = scene.TableMesh();
  const RayScene rs = NearRayScene(scene, table, near);
  const std::vector<int> near_grasp = ObjectsNear(scene, bounds, BaseBounds(boxes, T_grasp), 0.0);
  AnalyticLabel(scene, near_grasp, hand, grasp, config, r);

  const auto solid = Shrunk(boxes, config.collision_tolerance_m);
  // A collision rejects the grasp before any physics: the hand never closed.
  auto rejected = [&](TrialOutcome outcome, int with, const char* pose) {
    r.outcome = outcome;
    r.collided_with = with;
    r.final_width_m = hand.max_aperture_m();
    r.reason = std::string("hand at the ") + pose + " pose intersects " + ObjectName(scene, with);
    return r;
  };
  const int pre = BoxesCollide(scene, table, near, rs, solid, T_pre);
  if (pre != -2) return rejected(TrialOutcome::kCollisionPregrasp, pre, "pre-grasp");
  bool approach_free = true;
  if (config.style == TrialStyle::kTongs) {
    const int at = BoxesCollide(scene, table, near, rs, solid, T_grasp);
    if (at != -2) return rejected(TrialOutcome::kCollisionGrasp, at, "grasp");
    approach_free = BoxesCollide(scene, table, near, rs, Shrunk(swept, config.collision_tolerance_m), T_grasp) == -2;
  } else {
    approach_free = false;  // VGN: move in 2 mm steps and stop at the first contact
  }

  // 2. Physics. Objects that the hand (or what it lifts) can reach are free bodies; the others
  // stay as static hulls, supporting their neighbours (a settled scene does not move unless
  // touched, and a static far object costs no contact work against its neighbours).
  const bool vgn = config.style == TrialStyle::kVgn;
  const bool side_grasp = approach.dot(Vec3(0, 0, -1)) < std::cos(60.0 * std::numbers::pi / 180.0);
  Aabb reach = swept_bounds;
  {
    const double up = config.lift_height_m + config.shake_amplitude_m;
    Aabb lifted = BaseBounds(boxes, T_grasp);
    lifted.max.z() += up;
    lifted.min.z() -= config.shake_amplitude_m;
    if (vgn && !side_grasp) {  // VGN backs off along the approach instead
      lifted.Extend(T_grasp.translation() - config.lift_height_m * approach);
    }
    lifted.min.array() -= config.shake_amplitude_m;
    lifted.max.array() += config.shake_amplitude_m;
    reach.Extend(lifted.min);
    reach.Extend(lifted.max);
  }
  // Objects within 1 cm of the hand's reach move freely, and those near where they would be
  // lifted to. Measured on 8-object YCB piles: 3 cm (every object free) cost 0.16 s CPU per
  // physics trial, 1 cm 0.14 s, 1 cm without the second round 0.09 s.
  constexpr double kFreeMargin = 0.01;  // [m]
  std::vector<uint8_t> is_free(n, 0);
  for (int i : ObjectsNear(scene, bounds, reach, kFreeMargin)) is_free[static_cast<std::size_t>(i)] = 1;
  // ... and what touches those, lifted with them (one round of growth).
  Aabb grown = reach;
  for (std::size_t i = 0; i < n; ++i)
    if (is_free[i]) {
      Aabb b = bounds[i];
      b.max.z() += config.lift_height_m + config.shake_amplitude_m;
      grown.Extend(b.min);
      grown.Extend(b.max);
    }
  for (int i : ObjectsNear(scene, bounds, grown, kFreeMargin)) is_free[static_cast<std::size_t>(i)] = 1;

  TrialWorld w(scene, is_free, hand, L, T_pre, config);
  w.SetGrip(-1.0);  // held open during the approach
  const double off = config.pregrasp_offset_m;
  auto unstable = [&](const char* phase) {
    r.outcome = TrialOutcome::kUnstable;
    r.reason = std::string("simulation diverged while ") + phase;
    r.sim_time_s = w.time_s();
    r.final_width_m = w.width_m();
    return r;
  };
  if (approach_free) {
    // Nothing in the swept volume: the approach cannot touch anything; start at the grasp.
    w.SetHandOffset(Vec3(off, 0, 0));
  } else {
    w.SetHandOffset(Vec3::Zero());
    constexpr double kVgnStep = 0.002;  // VGN's 2 mm approach steps
    auto stop = [&] { return vgn && w.HandTouches(); };
    if (!w.Move(Vec3(off, 0, 0), config.lift_speed_m_s, stop, kVgnStep)) return unstable("approaching");
  }

  if (!w.Close(config.close_time_s)) return unstable("closing");
  const std::vector<uint8_t> touch0 = w.FingerContacts();
  bool between = false;
  for (uint8_t t : touch0) between |= t == 3;
  if (w.width_m() > 0.002) between = true;  // something stopped the fingers
  const Mat3 R_hand = T_grasp.linear();
  if (!between && !vgn) {
    r.outcome = TrialOutcome::kEmpty;
    r.final_width_m = w.width_m();
    r.sim_time_s = w.time_s();
    r.reason = "fingers closed on nothing";
    for (std::size_t i = 0; i < n; ++i) r.T_base_objects_after[i] = w.ObjectPose(i);
    return r;
  }

  if (!vgn) {
    // Lift along +z of the base frame, then shake along the hand axis: d(t) = A sin(2 pi f t).
    if (!w.Move(R_hand.transpose() * Vec3(0, 0, config.lift_height_m), config.lift_speed_m_s))
      return unstable("lifting");
    const double A = config.shake_amplitude_m, omega = 2 * std::numbers::pi * config.shake_frequency_hz;
    if (A > 0 && config.shake_time_s > 0) {
      const double t0 = w.time_s();
      const Vec3 base = w.hand_offset();
      const int steps = static_cast<int>(std::ceil(config.shake_time_s / w.dt()));
      for (int s = 0; s < steps; ++s) {
        const double t = w.time_s() - t0;
        // Velocity that lands on the sinusoid at the end of the step.
        const double next = A * std::sin(omega * (t + w.dt())), now = w.hand_offset().z() - base.z();
        if (!w.Step(Vec3(0, 0, (next - now) / w.dt()))) return unstable("shaking");
      }
    }
  } else {
    const Vec3 retreat = side_grasp ? Vec3(R_hand.transpose() * Vec3(0, 0, config.lift_height_m))
                                    : Vec3(-config.lift_height_m, 0, 0);
    if (!w.Move(retreat, config.lift_speed_m_s)) return unstable("retreating");
  }

  // 3. Decide.
  const std::vector<uint8_t> touch = w.FingerContacts();
  r.final_width_m = w.width_m();
  r.sim_time_s = w.time_s();
  for (std::size_t i = 0; i < n; ++i) r.T_base_objects_after[i] = w.ObjectPose(i);
  for (std::size_t i = 0; i < n; ++i) {
    const bool held = vgn ? touch[i] != 0 : (touch[i] == 3 && w.Rise(i) >= config.min_lift_m);
    if (held) r.held.push_back(static_cast<int>(i));
  }
  const bool wide = r.final_width_m > config.vgn_min_width_fraction * hand.max_aperture_m();
  if (!r.held.empty() && (!vgn || wide)) {
    r.outcome = TrialOutcome::kSuccess;
    r.reason = "holding " + ObjectName(scene, r.held[0]);
    if (r.held.size() > 1) r.reason += " and " + std::to_string(r.held.size() - 1) + " more";
    return r;
  }
  if (vgn && !between) {
    r.outcome = TrialOutcome::kEmpty;
    r.reason = "fingers closed on nothing";
    r.held.clear();
    return r;
  }
  r.outcome = TrialOutcome::kSlipped;
  r.reason = vgn && !r.held.empty() ? "opening below the minimal width after the retreat"
                                    : (vgn ? "nothing in the fingers after the retreat"
                                           : "nothing stayed between the fingers through lift and shake");
  r.held.clear();
  return r;
}

}  // namespace tongs
