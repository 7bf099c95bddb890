#include "sim/scene_gen.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>

#include "geometry/error.h"
#include "geometry/random.h"
#include "sim/mesh_io.h"

namespace tongs {

void MeshSetConfig::Validate(std::string_view p) const {
  TONGS_CHECK(std::isfinite(scale) && scale > 0, p, "scale must be > 0, got ", scale);
  TONGS_CHECK(max_extent_m > 0, p, "max_extent_m must be > 0, got ", max_extent_m);
  TONGS_CHECK(fit_extent_m > 0 && fit_extent_m <= max_extent_m, p, "fit_extent_m must be in (0, max_extent_m], got ",
              fit_extent_m);
}

std::vector<MeshAsset> LoadMeshSet(const std::string& dir, const MeshSetConfig& config) {
  config.Validate("mesh_set.");
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw IoError("mesh set ", dir, ": not a directory");
  std::map<std::string, double> overrides;
  const fs::path scales = fs::path(dir) / "scales.txt";
  if (fs::exists(scales, ec)) {
    std::ifstream f(scales);
    std::string line;
    int no = 0;
    while (std::getline(f, line)) {
      ++no;
      const std::size_t hash = line.find('#');
      if (hash != std::string::npos) line.resize(hash);
      std::istringstream ls(line);
      std::string file;
      double s = 0;
      if (!(ls >> file)) continue;
      if (!(ls >> s) || !(std::isfinite(s) && s > 0))
        throw IoError("mesh set ", scales.string(), " line ", no, ": expected '<file> <scale>' with scale > 0");
      overrides[file] = s;
    }
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string ext = e.path().extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (e.is_regular_file() && (ext == ".obj" || ext == ".stl" || ext == ".ply")) files.push_back(e.path());
  }
  if (ec) throw IoError("mesh set ", dir, ": ", ec.message());
  std::sort(files.begin(), files.end());
  std::vector<MeshAsset> out;
  for (const auto& p : files) {
    MeshAsset a;
    a.name = p.stem().string();
    a.path = p.string();
    a.mesh = LoadMesh(a.path, 1.0);
    const auto it = overrides.find(p.filename().string());
    if (it != overrides.end()) {
      a.scale = it->second;
    } else {
      a.scale = config.scale;
      const double longest = Bounds(a.mesh).extent().maxCoeff() * a.scale;
      if (longest > config.max_extent_m) a.scale *= config.fit_extent_m / longest;
    }
    ScaleInPlace(a.mesh, a.scale);
    out.push_back(std::move(a));
  }
  if (out.empty()) throw IoError("mesh set ", dir, ": no .obj, .stl or .ply files");
  return out;
}

void SceneGenConfig::Validate(std::string_view p) const {
  TONGS_CHECK(n_objects >= 1 && n_objects <= 64, p, "n_objects must be in [1, 64], got ", n_objects);
  TONGS_CHECK(workspace_size_m > 0, p, "workspace_size_m must be > 0, got ", workspace_size_m);
  TONGS_CHECK(std::isfinite(origin_x_m) && std::isfinite(origin_y_m), p, "origin must be finite");
  TONGS_CHECK(drop_height_m > 0, p, "drop_height_m must be > 0, got ", drop_height_m);
  TONGS_CHECK(pile_scale_min > 0 && pile_scale_min <= pile_scale_max, p,
              "pile_scale_min must be in (0, pile_scale_max], got ", pile_scale_min, " > ", pile_scale_max);
  TONGS_CHECK(packed_scale_min > 0 && packed_scale_min <= packed_scale_max, p,
              "packed_scale_min must be in (0, packed_scale_max], got ", packed_scale_min, " > ", packed_scale_max);
  TONGS_CHECK(pile_rest_s > 0, p, "pile_rest_s must be > 0, got ", pile_rest_s);
  TONGS_CHECK(box_margin_m >= 0 && 2 * box_margin_m < workspace_size_m, p,
              "box_margin_m must be in [0, workspace_size_m / 2), got ", box_margin_m);
  TONGS_CHECK(box_height_m > 0, p, "box_height_m must be > 0, got ", box_height_m);
  TONGS_CHECK(packed_xy_min_m >= 0 && packed_xy_min_m <= packed_xy_max_m && packed_xy_max_m <= workspace_size_m, p,
              "packed_xy_min_m/max_m must satisfy 0 <= min <= max <= workspace_size_m, got ", packed_xy_min_m, ", ",
              packed_xy_max_m);
  TONGS_CHECK(packed_attempts >= 1, p, "packed_attempts must be >= 1, got ", packed_attempts);
  TONGS_CHECK(isolated_drop_m >= 0, p, "isolated_drop_m must be >= 0, got ", isolated_drop_m);
  physics.Validate(std::string(p) + "physics.");
  table.Validate(std::string(p) + "table.");
}

SceneGenConfig VgnSceneConfig(SceneLayout layout) {
  SceneGenConfig c;
  c.layout = layout;
  c.origin_x_m = 0.0;
  c.origin_y_m = 0.0;
  return c;
}

Vec3 WorkspaceCentre(const SceneGenConfig& c) {
  return Vec3(c.origin_x_m + c.workspace_size_m / 2, c.origin_y_m + c.workspace_size_m / 2, 0.0);
}

namespace {

// Per-scene RNG streams: index = candidate object, draw = a fixed slot.
enum : uint64_t { kAsset, kScale, kX, kY, kYaw, kQuat = 8 /* 4 normals: 8..11 */, kSlots = 16 };

Mat3 UniformRotation(uint64_t seed, uint64_t index) {
  // Normalised 4-D Gaussian: a uniform quaternion (Shoemake's alternative, Marsaglia 1972).
  Eigen::Vector4d q;
  for (int k = 0; k < 4; ++k) q[k] = RandomNormal(seed, index, kQuat + static_cast<uint64_t>(k));
  if (q.norm() < 1e-9) q = Eigen::Vector4d(1, 0, 0, 0);
  q.normalize();
  return Quat(q[0], q[1], q[2], q[3]).toRotationMatrix();
}

double Uniform(uint64_t seed, uint64_t index, uint64_t draw, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(RandomUniform(seed, index, draw));
}

SceneObject Candidate(const std::vector<MeshAsset>& set, uint64_t seed, uint64_t i, double smin, double smax) {
  const MeshAsset& a = set[RandomBelow(static_cast<uint32_t>(set.size()), seed, i, kAsset)];
  const double s = Uniform(seed, i, kScale, smin, smax);
  SceneObject o;
  o.name = a.name;
  o.kind = Primitive::kMesh;
  o.source = a.path;
  o.scale = a.scale * s;
  o.mesh = a.mesh;
  if (s != 1.0) ScaleInPlace(o.mesh, s);
  o.dimensions_m = Bounds(o.mesh).extent();
  return o;
}

// Far from the workspace and from each other, above the table plane (it is infinite).
Isometry3 ParkingPose(std::size_t i) {
  Isometry3 T = Isometry3::Identity();
  T.translation() = Vec3(50.0 + 2.0 * static_cast<double>(i), 50.0, 5.0);
  return T;
}

// The pose with rotation R whose bounding box is centred at (x, y) with its bottom at z_bottom.
Isometry3 PlaceBottom(const TriangleMesh& mesh, const Mat3& R, double x, double y, double z_bottom) {
  Isometry3 T = Isometry3::Identity();
  T.linear() = R;
  const Aabb b = Bounds(mesh, T);
  T.translation() = Vec3(x - b.centre().x(), y - b.centre().y(), z_bottom - b.min.z());
  return T;
}

bool InWorkspace(const SceneGenConfig& c, const SceneObject& o, const Isometry3& T) {
  const Vec3 p = T * Centroid(o.mesh);
  return p.x() >= c.origin_x_m && p.x() <= c.origin_x_m + c.workspace_size_m && p.y() >= c.origin_y_m &&
         p.y() <= c.origin_y_m + c.workspace_size_m && p.z() >= -0.01 && p.z() <= c.workspace_size_m;
}

Scene Finish(const SceneGenConfig& c, std::vector<SceneObject>& cands, PhysicsWorld& w) {
  Scene s;
  s.table = c.table;
  const Vec3 centre = WorkspaceCentre(c);
  s.table.centre_x_m = centre.x();
  s.table.centre_y_m = centre.y();
  for (std::size_t i = 0; i < cands.size(); ++i) {
    if (w.held(i)) continue;
    cands[i].T_base_object = w.Pose(i);
    s.objects.push_back(std::move(cands[i]));
  }
  return s;
}

// VGN remove_and_wait: remove the objects outside the workspace, settle, until none leave.
void RemoveOutsideAndWait(const SceneGenConfig& c, const std::vector<SceneObject>& cands, PhysicsWorld& w) {
  for (int round = 0; round < 8; ++round) {
    bool removed = false;
    for (std::size_t i = 0; i < cands.size(); ++i) {
      if (w.held(i) || InWorkspace(c, cands[i], w.Pose(i))) continue;
      w.SetHeld(i, true);
      w.SetPose(i, ParkingPose(i));
      removed = true;
    }
    if (!removed) return;
    w.Settle(c.physics.max_settle_s);
  }
}

Scene MakePile(const std::vector<MeshAsset>& set, const SceneGenConfig& c, uint64_t seed) {
  std::vector<SceneObject> cands;
  for (int i = 0; i < c.n_objects; ++i) {
    cands.push_back(Candidate(set, seed, static_cast<uint64_t>(i), c.pile_scale_min, c.pile_scale_max));
    cands.back().T_base_object = ParkingPose(static_cast<std::size_t>(i));
  }
  BoxWalls box;
  box.min_x_m = c.origin_x_m + c.box_margin_m;
  box.min_y_m = c.origin_y_m + c.box_margin_m;
  box.max_x_m = c.origin_x_m + c.workspace_size_m - c.box_margin_m;
  box.max_y_m = c.origin_y_m + c.workspace_size_m - c.box_margin_m;
  box.height_m = c.box_height_m;
  PhysicsWorld w(cands, c.physics, box);
  for (std::size_t i = 0; i < cands.size(); ++i) w.SetHeld(i, true);
  const double lo = c.workspace_size_m / 3, hi = 2 * c.workspace_size_m / 3;
  for (std::size_t i = 0; i < cands.size(); ++i) {
    const uint64_t k = static_cast<uint64_t>(i);
    const Mat3 R = UniformRotation(seed, k);
    const double x = c.origin_x_m + Uniform(seed, k, kX, lo, hi), y = c.origin_y_m + Uniform(seed, k, kY, lo, hi);
    // Released with its box centre at the drop height, and never inside what already fell.
    double top = 0;
    for (std::size_t j = 0; j < i; ++j) top = std::max(top, Bounds(cands[j].mesh, w.Pose(j)).max.z());
    Isometry3 T = PlaceBottom(cands[i].mesh, R, x, y, 0.0);
    const double half = 0.5 * Bounds(cands[i].mesh, T).extent().z();
    T = PlaceBottom(cands[i].mesh, R, x, y, std::max(c.drop_height_m - half, top + 0.005));
    w.SetHeld(i, false);
    w.SetPose(i, T);
    w.Settle(c.pile_rest_s);
  }
  w.RemoveBox();
  w.Settle(c.physics.max_settle_s);
  RemoveOutsideAndWait(c, cands, w);
  return Finish(c, cands, w);
}

Scene MakePacked(const std::vector<MeshAsset>& set, const SceneGenConfig& c, uint64_t seed) {
  std::vector<SceneObject> cands;
  for (int i = 0; i < c.packed_attempts; ++i) {
    cands.push_back(Candidate(set, seed, static_cast<uint64_t>(i), c.packed_scale_min, c.packed_scale_max));
    cands.back().T_base_object = ParkingPose(static_cast<std::size_t>(i));
  }
  PhysicsWorld w(cands, c.physics);
  for (std::size_t i = 0; i < cands.size(); ++i) w.SetHeld(i, true);
  int placed = 0;
  for (std::size_t i = 0; i < cands.size() && placed < c.n_objects; ++i) {
    const uint64_t k = static_cast<uint64_t>(i);
    const Mat3 R = Eigen::AngleAxisd(Uniform(seed, k, kYaw, 0, 2 * std::numbers::pi), Vec3::UnitZ()).toRotationMatrix();
    const double x = c.origin_x_m + Uniform(seed, k, kX, c.packed_xy_min_m, c.packed_xy_max_m);
    const double y = c.origin_y_m + Uniform(seed, k, kY, c.packed_xy_min_m, c.packed_xy_max_m);
    w.SetPose(i, PlaceBottom(cands[i].mesh, R, x, y, 0.002));  // VGN: 2 mm above the table
    if (w.TouchesOtherObject(i)) {
      w.SetPose(i, ParkingPose(i));
      continue;
    }
    w.SetHeld(i, false);
    w.Settle(c.physics.max_settle_s);
    RemoveOutsideAndWait(c, cands, w);
    placed += w.held(i) ? 0 : 1;
  }
  return Finish(c, cands, w);
}

}  // namespace

Scene MakeIsolatedScene(const MeshAsset& asset, const SceneGenConfig& c, uint64_t seed) {
  c.Validate("scene.");
  TONGS_CHECK(!asset.mesh.empty(), "scene: mesh asset ", asset.name, " is empty");
  std::vector<SceneObject> cands{Candidate({asset}, seed, 0, 1.0, 1.0)};
  const Vec3 centre = WorkspaceCentre(c);
  cands[0].T_base_object = PlaceBottom(cands[0].mesh, UniformRotation(seed, 0), centre.x(), centre.y(), c.isolated_drop_m);
  PhysicsWorld w(cands, c.physics);
  w.Settle(c.physics.max_settle_s);
  // Slide the resting object back to the centre: a horizontal shift keeps the pose stable.
  Isometry3 T = w.Pose(0);
  const Aabb b = Bounds(cands[0].mesh, T);
  T.translation() += Vec3(centre.x() - b.centre().x(), centre.y() - b.centre().y(), 0.0);
  w.SetPose(0, T);
  return Finish(c, cands, w);
}

Scene MakeScene(const std::vector<MeshAsset>& set, const SceneGenConfig& c, uint64_t seed) {
  c.Validate("scene.");
  TONGS_CHECK(!set.empty(), "scene: the mesh set is empty");
  switch (c.layout) {
    case SceneLayout::kIsolated:
      return MakeIsolatedScene(set[RandomBelow(static_cast<uint32_t>(set.size()), seed, 0, kAsset)], c, seed);
    case SceneLayout::kPacked:
      return MakePacked(set, c, seed);
    case SceneLayout::kPile:
    default:
      return MakePile(set, c, seed);
  }
}

}  // namespace tongs
