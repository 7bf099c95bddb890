#include "sim/physics.h"

#include <mujoco/mujoco.h>

#include <cmath>
#include <cstring>
#include <mutex>
#include <sstream>
#include <string>

#include "geometry/error.h"
#include "sim/mesh_io.h"
#include "sim/mujoco_load.h"

namespace tongs {

void PhysicsConfig::Validate(std::string_view p) const {
  TONGS_CHECK(timestep_s > 0 && timestep_s <= 0.01, p, "timestep_s must be in (0, 0.01], got ", timestep_s);
  TONGS_CHECK(friction > 0 && std::isfinite(friction), p, "friction must be > 0, got ", friction);
  TONGS_CHECK(torsional_friction >= 0, p, "torsional_friction must be >= 0, got ", torsional_friction);
  TONGS_CHECK(rolling_friction >= 0, p, "rolling_friction must be >= 0, got ", rolling_friction);
  TONGS_CHECK(density_kg_m3 > 0, p, "density_kg_m3 must be > 0, got ", density_kg_m3);
  TONGS_CHECK(rest_speed_m_s > 0, p, "rest_speed_m_s must be > 0, got ", rest_speed_m_s);
  TONGS_CHECK(rest_angular_rad_s > 0, p, "rest_angular_rad_s must be > 0, got ", rest_angular_rad_s);
  TONGS_CHECK(max_settle_s > 0, p, "max_settle_s must be > 0, got ", max_settle_s);
}

// mj_loadXML keeps global parser state in 2.2.2 (mj_freeLastXML): one load at a time.
std::mutex& MujocoLoadMutex() {
  static std::mutex m;
  return m;
}

namespace {
// MuJoCo's default warning handler prints and writes MUJOCO_LOG.TXT into the working directory;
// warnings (e.g. an unstable simulation) are read from mjData::warning instead.
void QuietWarning(const char*) {}
}  // namespace

mjModel* sim_internal::LoadMjcf(const std::string& xml,
                                const std::vector<std::pair<std::string, std::string>>& files, const char* what) {
  std::lock_guard<std::mutex> lock(MujocoLoadMutex());
  mju_user_warning = &QuietWarning;
  auto vfs = std::make_unique<mjVFS>();  // ~2 MB: heap (toolchain.md)
  mj_defaultVFS(vfs.get());
  auto add = [&](const std::string& name, const std::string& bytes) {
    if (mj_makeEmptyFileVFS(vfs.get(), name.c_str(), static_cast<int>(bytes.size())) != 0) {
      mj_deleteVFS(vfs.get());
      throw RuntimeError("MuJoCo VFS: cannot add ", name, " (", bytes.size(), " bytes)");
    }
    std::memcpy(vfs->filedata[mj_findFileVFS(vfs.get(), name.c_str())], bytes.data(), bytes.size());
  };
  for (const auto& [name, bytes] : files) add(name, bytes);
  add("model.xml", xml);
  char err[1024] = {0};
  mjModel* m = mj_loadXML("model.xml", vfs.get(), err, sizeof(err));
  mj_deleteVFS(vfs.get());
  if (!m) throw RuntimeError("MuJoCo could not compile ", what, ": ", err);
  return m;
}

namespace {

// Element names "m3.stl", "o3", "g3". (Appending instead of operator+ sidesteps GCC 12's false
// -Wrestrict on `"m" + std::to_string(i)`.)
std::string Name(const char* prefix, std::size_t i, const char* suffix = "") {
  std::string s(prefix);
  s.append(std::to_string(i));
  s.append(suffix);
  return s;
}

Isometry3 PoseFromQuat(const mjtNum* pos, const mjtNum* quat_wxyz) {
  Isometry3 T = Isometry3::Identity();
  T.linear() = Quat(quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]).normalized().toRotationMatrix();
  T.translation() = Vec3(pos[0], pos[1], pos[2]);
  return T;
}

}  // namespace

struct PhysicsWorld::Impl {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  PhysicsConfig cfg;
  std::vector<int> body, geom, qpos_adr, dof_adr;
  std::vector<Isometry3> T_body_object;  // constant: MuJoCo's mesh recentring, measured at build
  std::vector<uint8_t> is_held;
  std::vector<std::array<mjtNum, 7>> held_qpos;
  int box_mocap = -1;
  ~Impl() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }
  void WriteBodyPose(std::size_t i, const Isometry3& T_base_object) {
    const Isometry3 T_base_body = T_base_object * T_body_object[i].inverse();
    mjtNum* q = d->qpos + qpos_adr[i];
    const Quat r(T_base_body.linear());
    q[0] = T_base_body.translation().x(); q[1] = T_base_body.translation().y(); q[2] = T_base_body.translation().z();
    q[3] = r.w(); q[4] = r.x(); q[5] = r.y(); q[6] = r.z();
    for (int k = 0; k < 6; ++k) d->qvel[dof_adr[i] + k] = 0;
  }
};

PhysicsWorld::PhysicsWorld(const std::vector<SceneObject>& objects, const PhysicsConfig& config,
                           const std::optional<BoxWalls>& box)
    : impl_(std::make_unique<Impl>()) {
  config.Validate("physics.");
  impl_->cfg = config;
  // Contacts: condim 6 (sliding, torsional and rolling friction) with elliptic cones and
  // impratio 10. Measured on VGN piles of the shared meshes: with MuJoCo's pyramidal cones and
  // condim 3-4, settled piles kept creeping 2-5 mm/s and balls rolled on for seconds, so
  // "settled" scenes drifted 3 cm in the next 0.5 s; with these settings the drift is < 1 mm.
  std::ostringstream x;
  x.precision(17);
  x << "<mujoco model=\"tongs\">\n<compiler autolimits=\"true\" angle=\"radian\"/>\n"
    << "<option timestep=\"" << config.timestep_s << "\" gravity=\"0 0 -9.81\" cone=\"elliptic\" impratio=\"10\"/>\n"
    << "<default><geom condim=\"6\" friction=\"" << config.friction << " " << config.torsional_friction << " "
    << config.rolling_friction << "\"/></default>\n<asset>\n";
  for (std::size_t i = 0; i < objects.size(); ++i) x << "<mesh name=\"m" << i << "\" file=\"m" << i << ".stl\"/>\n";
  x << "</asset>\n<worldbody>\n<geom name=\"table\" type=\"plane\" size=\"2 2 0.1\"/>\n";
  if (box) {
    const double t = box->thickness_m, h = box->height_m;
    const double cx = 0.5 * (box->min_x_m + box->max_x_m), cy = 0.5 * (box->min_y_m + box->max_y_m);
    const double hx = 0.5 * (box->max_x_m - box->min_x_m) + t, hy = 0.5 * (box->max_y_m - box->min_y_m) + t;
    x << "<body name=\"box\" mocap=\"true\" pos=\"" << cx << " " << cy << " 0\">\n";
    x << "<geom type=\"box\" pos=\"" << -(hx - t / 2) << " 0 " << h / 2 << "\" size=\"" << t / 2 << " " << hy << " " << h / 2 << "\"/>\n";
    x << "<geom type=\"box\" pos=\"" << (hx - t / 2) << " 0 " << h / 2 << "\" size=\"" << t / 2 << " " << hy << " " << h / 2 << "\"/>\n";
    x << "<geom type=\"box\" pos=\"0 " << -(hy - t / 2) << " " << h / 2 << "\" size=\"" << hx << " " << t / 2 << " " << h / 2 << "\"/>\n";
    x << "<geom type=\"box\" pos=\"0 " << (hy - t / 2) << " " << h / 2 << "\" size=\"" << hx << " " << t / 2 << " " << h / 2 << "\"/>\n";
    x << "</body>\n";
  }
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const Isometry3& T = objects[i].T_base_object;
    const Quat q(T.linear());
    x << "<body name=\"o" << i << "\" pos=\"" << T.translation().x() << " " << T.translation().y() << " "
      << T.translation().z() << "\" quat=\"" << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << "\">"
      << "<freejoint/><geom name=\"g" << i << "\" type=\"mesh\" mesh=\"m" << i << "\" density=\""
      << config.density_kg_m3 << "\"/></body>\n";
  }
  x << "</worldbody>\n</mujoco>\n";
  const std::string xml = x.str();

  std::vector<std::pair<std::string, std::string>> files;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    TONGS_CHECK(!objects[i].mesh.empty(), "physics: object ", i, " (", objects[i].name, ") has an empty mesh");
    files.emplace_back(Name("m", i, ".stl"), EncodeBinaryStl(objects[i].mesh));
  }
  impl_->m = sim_internal::LoadMjcf(xml, files, "the scene");
  impl_->d = mj_makeData(impl_->m);
  if (!impl_->d) throw RuntimeError("MuJoCo: mj_makeData failed");
  const mjModel* m = impl_->m;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const int b = mj_name2id(m, mjOBJ_BODY, Name("o", i).c_str());
    const int g = mj_name2id(m, mjOBJ_GEOM, Name("g", i).c_str());
    TONGS_DASSERT(b >= 0 && g >= 0);
    const int j = m->body_jntadr[b];
    impl_->body.push_back(b);
    impl_->geom.push_back(g);
    impl_->qpos_adr.push_back(m->jnt_qposadr[j]);
    impl_->dof_adr.push_back(m->jnt_dofadr[j]);
  }
  if (box) impl_->box_mocap = m->body_mocapid[mj_name2id(m, mjOBJ_BODY, "box")];
  mj_forward(impl_->m, impl_->d);
  // T_body_object = T_base_body^-1 * T_base_object at the known initial poses.
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const Isometry3 T_base_body = PoseFromQuat(impl_->d->xpos + 3 * impl_->body[i], impl_->d->xquat + 4 * impl_->body[i]);
    impl_->T_body_object.push_back(T_base_body.inverse() * objects[i].T_base_object);
  }
  impl_->is_held.assign(objects.size(), 0);
  impl_->held_qpos.resize(objects.size());
}

PhysicsWorld::~PhysicsWorld() = default;

std::size_t PhysicsWorld::num_objects() const noexcept { return impl_->body.size(); }
double PhysicsWorld::time_s() const noexcept { return impl_->d->time; }

void PhysicsWorld::SetPose(std::size_t i, const Isometry3& T) {
  TONGS_CHECK(i < num_objects(), "physics: object index ", i, " out of range");
  impl_->WriteBodyPose(i, T);
  if (impl_->is_held[i]) std::memcpy(impl_->held_qpos[i].data(), impl_->d->qpos + impl_->qpos_adr[i], 7 * sizeof(mjtNum));
  mj_forward(impl_->m, impl_->d);
}

Isometry3 PhysicsWorld::Pose(std::size_t i) const {
  TONGS_CHECK(i < num_objects(), "physics: object index ", i, " out of range");
  // qpos is authoritative after a step (xpos/xquat lag until the next forward pass).
  const mjtNum* q = impl_->d->qpos + impl_->qpos_adr[i];
  return PoseFromQuat(q, q + 3) * impl_->T_body_object[i];
}

void PhysicsWorld::SetHeld(std::size_t i, bool h) {
  TONGS_CHECK(i < num_objects(), "physics: object index ", i, " out of range");
  impl_->is_held[i] = h ? 1 : 0;
  if (h) {
    std::memcpy(impl_->held_qpos[i].data(), impl_->d->qpos + impl_->qpos_adr[i], 7 * sizeof(mjtNum));
    for (int k = 0; k < 6; ++k) impl_->d->qvel[impl_->dof_adr[i] + k] = 0;
  }
}

bool PhysicsWorld::held(std::size_t i) const { return impl_->is_held.at(i) != 0; }

void PhysicsWorld::RemoveBox() {
  if (impl_->box_mocap < 0) return;
  impl_->d->mocap_pos[3 * impl_->box_mocap + 2] = 100.0;  // far above: no contacts from the next step on
  mj_forward(impl_->m, impl_->d);
}

void PhysicsWorld::Step(int steps) {
  for (int s = 0; s < steps; ++s) {
    mj_step(impl_->m, impl_->d);
    for (std::size_t i = 0; i < num_objects(); ++i) {
      if (!impl_->is_held[i]) continue;
      std::memcpy(impl_->d->qpos + impl_->qpos_adr[i], impl_->held_qpos[i].data(), 7 * sizeof(mjtNum));
      for (int k = 0; k < 6; ++k) impl_->d->qvel[impl_->dof_adr[i] + k] = 0;
    }
  }
  if (impl_->d->warning[mjWARN_BADQACC].number > 0)
    throw RuntimeError("MuJoCo simulation became unstable (bad qacc) at t = ", impl_->d->time, " s");
}

bool PhysicsWorld::AtRest() const {
  for (std::size_t i = 0; i < num_objects(); ++i) {
    if (impl_->is_held[i]) continue;
    const mjtNum* v = impl_->d->qvel + impl_->dof_adr[i];
    const double lin = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    const double ang = std::sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
    if (lin > impl_->cfg.rest_speed_m_s || ang > impl_->cfg.rest_angular_rad_s) return false;
  }
  return true;
}

double PhysicsWorld::Settle(double max_s, double min_s) {
  const double t0 = time_s();
  while (time_s() - t0 < max_s) {
    Step(10);
    if (time_s() - t0 >= min_s && AtRest()) break;
  }
  return time_s() - t0;
}

bool PhysicsWorld::TouchesOtherObject(std::size_t i, double margin_m) {
  TONGS_CHECK(i < num_objects(), "physics: object index ", i, " out of range");
  mj_forward(impl_->m, impl_->d);
  const int gi = impl_->geom[i];
  for (int c = 0; c < impl_->d->ncon; ++c) {
    const mjContact& con = impl_->d->contact[c];
    if (con.geom1 != gi && con.geom2 != gi) continue;
    const int other = con.geom1 == gi ? con.geom2 : con.geom1;
    for (std::size_t k = 0; k < num_objects(); ++k)
      if (k != i && impl_->geom[k] == other && con.dist <= margin_m) return true;
  }
  return false;
}

}  // namespace tongs
