// Training-data generation (sim/datagen.h).
#include "sim/datagen.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <sstream>

#include "engine/planner.h"
#include "geometry/error.h"
#include "geometry/exec.h"
#include "geometry/preprocess.h"
#include "geometry/random.h"
#include "geometry/spatial_index.h"
#include "kernels/candidates.h"
#include "kernels/image_encoder.h"
#include "sim/camera.h"
#include "sim/mesh_io.h"
#include "sim/render.h"

namespace tongs {
namespace fs = std::filesystem;

namespace {

// Draw slots of the per-scene random keys (RandomBits(seed, scene_id, slot)).
enum SceneDraw : uint64_t {
  kDrawSceneSeed = 1, kDrawIsolated, kDrawCount, kDrawAzimuth, kDrawElevation, kDrawDistance,
  kDrawTargetX, kDrawTargetY, kDrawRender, kDrawCandidates, kDrawLabelSamples, kDrawSubset, kDrawMeshBase = 64,
};

// JSON visitor over VisitFields (the manifest records the config).
struct JsonWriter {
  std::ostringstream out;
  bool first = true;
  void Key(const char* name) {
    out << (first ? "" : ", ") << JsonQuote(name) << ": ";
    first = false;
  }
  void operator()(const char* name, bool v) { Key(name); out << (v ? "true" : "false"); }
  void operator()(const char* name, const std::string& v) { Key(name); out << JsonQuote(v); }
  void operator()(const char* name, double v) { Key(name); out.precision(17); out << v; }
  void operator()(const char* name, float v) { (*this)(name, static_cast<double>(v)); }
  template <class T>
    requires std::is_integral_v<T>
  void operator()(const char* name, T v) { Key(name); out << +v; }
  template <class T>
    requires(!std::is_arithmetic_v<T> && !std::is_same_v<T, std::string>)
  void operator()(const char* name, T& nested) {
    Key(name);
    JsonWriter inner;
    nested.VisitFields(inner);
    out << "{" << inner.out.str() << "}";
  }
  template <class E, std::size_t N>
  void Enum(const char* name, E& v, const EnumEntry<E> (&table)[N]) {
    Key(name);
    out << JsonQuote(std::string(EnumName(table, v)));
  }
};

template <class T>
std::string ToJsonObject(T cfg) {
  JsonWriter w;
  cfg.VisitFields(w);
  std::ostringstream o;
  o << '{' << w.out.str() << '}';
  return o.str();
}

double Lerp(double a, double b, float u) { return a + (b - a) * static_cast<double>(u); }

// The hand's bounding-sphere radius about the sample for a closing box (bottom, top, center).
double HandReach(const HandGeometry& h, double bottom, double top, double center) {
  const double x = std::max(std::abs(bottom - h.palm_thickness_m), std::abs(top));
  const double y = std::abs(center) + 0.5 * h.outer_diameter_m;
  return std::sqrt(x * x + y * y + h.height_m * h.height_m) + 1e-3;
}

struct Box {
  double lo[3], hi[3];
  bool ContainsOpen(double x, double y, double z) const {
    return x > lo[0] && x < hi[0] && y > lo[1] && y < hi[1] && z > lo[2] && z < hi[2];
  }
};

}  // namespace

void DatagenConfig::Validate(std::string_view p) const {
  TONGS_CHECK(num_scenes >= 1, p, "num_scenes must be >= 1, got ", num_scenes);
  TONGS_CHECK(scenes_per_shard >= 1, p, "scenes_per_shard must be >= 1, got ", scenes_per_shard);
  TONGS_CHECK(isolated_fraction >= 0 && isolated_fraction <= 1, p, "isolated_fraction must be in [0, 1], got ",
              isolated_fraction);
  TONGS_CHECK(clutter_min_objects >= 1 && clutter_min_objects <= clutter_max_objects && clutter_max_objects <= 15, p,
              "clutter_min_objects/clutter_max_objects must satisfy 1 <= min <= max <= 15, got ", clutter_min_objects,
              "/", clutter_max_objects);
  TONGS_CHECK(mesh_scale > 0, p, "mesh_scale must be > 0, got ", mesh_scale);
  TONGS_CHECK(mode_gpd || mode_improved, p, "at least one of mode_gpd, mode_improved must be true");
  TONGS_CHECK(num_samples >= 1 && num_samples <= 100000, p, "num_samples must be in [1, 100000], got ", num_samples);
  TONGS_CHECK(max_per_scene >= 1, p, "max_per_scene must be >= 1, got ", max_per_scene);
  TONGS_CHECK(camera_min_distance_m > 0 && camera_min_distance_m <= camera_max_distance_m, p,
              "camera distances must satisfy 0 < min <= max, got ", camera_min_distance_m, "/", camera_max_distance_m);
  TONGS_CHECK(camera_min_elevation_rad > 0 && camera_min_elevation_rad <= camera_max_elevation_rad &&
                  camera_max_elevation_rad <= std::numbers::pi / 2,
              p, "camera elevations must satisfy 0 < min <= max <= pi/2, got ", camera_min_elevation_rad, "/",
              camera_max_elevation_rad);
  TONGS_CHECK(label_spacing_m > 0.0002 && label_spacing_m < 0.05, p, "label_spacing_m must be in (0.0002, 0.05), got ",
              label_spacing_m);
  TONGS_CHECK(threads >= 1 && threads <= 1024, p, "threads must be in [1, 1024], got ", threads);
  antipodal.Validate(std::string(p) + "antipodal.");
  gripper.Validate(std::string(p) + "gripper.");
  DemoSceneConfig s = scene;
  s.n_objects = 1;
  s.Validate(std::string(p) + "scene.");
}

std::string DatagenConfig::ToJson() const { return ToJsonObject(*this); }

uint64_t DatagenConfig::Hash() const {
  DatagenConfig c = *this;
  c.threads = 1;  // the data do not depend on it
  return Fnv1a64(c.ToJson());
}

// ---------------------------------------------------------------------------------------------
// Scenes

std::vector<SceneObject> LoadObjectDirectory(const std::string& dir, double scale) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw IoError("objects directory '", dir, "' does not exist");
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return std::tolower(ch); });
    if (e.is_regular_file() && (ext == ".obj" || ext == ".stl" || ext == ".ply")) files.push_back(e.path().string());
  }
  if (ec) throw IoError("cannot list '", dir, "': ", ec.message());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw IoError("objects directory '", dir, "' holds no .obj/.stl/.ply mesh");
  std::vector<SceneObject> out;
  for (const std::string& f : files) {
    SceneObject o;
    o.name = fs::path(f).stem().string();
    o.kind = Primitive::kMesh;
    o.source = f;
    o.scale = scale;
    o.mesh = LoadMesh(f, scale);
    // Centre the mesh on its bounding box so that drops place it where intended.
    const Aabb b = Bounds(o.mesh);
    const Vec3f c = b.centre().cast<float>();
    for (Vec3f& v : o.mesh.vertices) v -= c;
    o.dimensions_m = b.extent();
    out.push_back(std::move(o));
  }
  return out;
}

Scene MakeDatagenScene(const DatagenConfig& config, uint32_t scene_id, const std::vector<SceneObject>& meshes,
                       bool* isolated_out) {
  const uint64_t seed = config.seed;
  const bool isolated = RandomUniform(seed, scene_id, kDrawIsolated) < config.isolated_fraction;
  const int span = config.clutter_max_objects - config.clutter_min_objects + 1;
  const int n = isolated ? 1
                         : config.clutter_min_objects +
                               static_cast<int>(RandomBelow(static_cast<uint32_t>(span), seed, scene_id, kDrawCount));
  if (isolated_out) *isolated_out = isolated;
  if (meshes.empty()) {
    DemoSceneConfig sc = config.scene;
    sc.seed = RandomBits(seed, scene_id, kDrawSceneSeed);
    sc.n_objects = n;
    return MakeDemoScene(sc);
  }
  // Mesh set: each object a random mesh in one of its six axis-aligned rests with a random yaw,
  // dropped onto the table or the pile (the same analytic drop as the demo scene).
  Scene scene;
  scene.table = config.scene.table;
  const uint64_t sseed = RandomBits(seed, scene_id, kDrawSceneSeed);
  for (int i = 0; i < n; ++i) {
    const auto idx = static_cast<uint64_t>(i);
    SceneObject o = meshes[RandomBelow(static_cast<uint32_t>(meshes.size()), sseed, idx, 0)];
    const uint32_t rest = RandomBelow(6, sseed, idx, 1);
    Mat3 R_rest = Mat3::Identity();
    const double h = std::numbers::pi / 2;
    if (rest == 1) R_rest = Eigen::AngleAxisd(std::numbers::pi, Vec3::UnitX()).toRotationMatrix();
    if (rest == 2) R_rest = Eigen::AngleAxisd(h, Vec3::UnitX()).toRotationMatrix();
    if (rest == 3) R_rest = Eigen::AngleAxisd(-h, Vec3::UnitX()).toRotationMatrix();
    if (rest == 4) R_rest = Eigen::AngleAxisd(h, Vec3::UnitY()).toRotationMatrix();
    if (rest == 5) R_rest = Eigen::AngleAxisd(-h, Vec3::UnitY()).toRotationMatrix();
    double pile_top = 0;
    for (const auto& p : scene.objects) pile_top = std::max(pile_top, Bounds(p.mesh, p.T_base_object).max.z());
    const double yaw = 2 * std::numbers::pi * RandomUniform(sseed, idx, 2);
    const double rad = config.scene.cluster_radius_m * std::sqrt(static_cast<double>(RandomUniform(sseed, idx, 3)));
    const double ang = 2 * std::numbers::pi * RandomUniform(sseed, idx, 4);
    Isometry3 T = Isometry3::Identity();
    T.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix() * R_rest;
    const Aabb local = Bounds(o.mesh, T);
    T.translation() = Vec3(config.scene.centre_x_m + rad * std::cos(ang), config.scene.centre_y_m + rad * std::sin(ang),
                           pile_top + 0.01 - local.min.z());
    const double drop = DropDistance(o.mesh, T, scene.objects, config.scene.sample_spacing_m);
    T.translation().z() -= drop - config.scene.contact_gap_m;
    o.T_base_object = T;
    scene.objects.push_back(std::move(o));
  }
  return scene;
}

// ---------------------------------------------------------------------------------------------
// Ground-truth labels

LabelCloud SampleSceneSurfaces(const Scene& scene, double spacing_m, uint64_t seed) {
  // Area-proportional random sampling (expected density 1 / spacing^2 on every face, however the
  // mesh is tessellated), counter-based so a scene always gives the same points.
  LabelCloud c;
  const double density = 1.0 / (spacing_m * spacing_m);
  uint64_t draw = 0;
  for (std::size_t o = 0; o < scene.objects.size(); ++o) {
    const SceneObject& obj = scene.objects[o];
    const Isometry3& T = obj.T_base_object;
    for (std::size_t t = 0; t < obj.mesh.triangles.size(); ++t, ++draw) {
      const auto& tri = obj.mesh.triangles[t];
      const Vec3 a = T * obj.mesh.vertices[tri[0]].cast<double>();
      const Vec3 b = T * obj.mesh.vertices[tri[1]].cast<double>();
      const Vec3 cc = T * obj.mesh.vertices[tri[2]].cast<double>();
      const Vec3 cr = (b - a).cross(cc - a);
      const double area2 = cr.norm();
      if (!(area2 > 0)) continue;
      const Vec3 n = cr / area2;
      const double expect = 0.5 * area2 * density;
      auto count = static_cast<std::size_t>(expect);
      if (RandomUniform(seed, draw, 0) < expect - static_cast<double>(count)) ++count;
      for (std::size_t k = 0; k < count; ++k) {
        double u = RandomUniform(seed, draw, 2 * k + 1), v = RandomUniform(seed, draw, 2 * k + 2);
        if (u + v > 1) { u = 1 - u; v = 1 - v; }
        const Vec3 p = a + u * (b - a) + v * (cc - a);
        c.x.push_back(static_cast<float>(p.x()));
        c.y.push_back(static_cast<float>(p.y()));
        c.z.push_back(static_cast<float>(p.z()));
        c.nx.push_back(static_cast<float>(n.x()));
        c.ny.push_back(static_cast<float>(n.y()));
        c.nz.push_back(static_cast<float>(n.z()));
        c.object.push_back(static_cast<int32_t>(o));
      }
    }
  }
  return c;
}

GroundTruthLabel LabelHand(const LabelCloud& cloud, const std::vector<uint32_t>& near, const Mat3& R,
                           const Vec3& s, double bottom, double top, double center, const HandGeometry& hand,
                           const AntipodalConfig& antipodal) {
  GroundTruthLabel out;
  const double fw = hand.finger_width_m, h = hand.height_m;
  const double half_gap = 0.5 * hand.max_aperture_m();
  // The physical hand (geometry/gripper.h HandVolumes, finite): two fingers from the palm to the
  // tips, the palm plate behind them. GPD's open-interval tests.
  const Box boxes[3] = {
      {{bottom, center - half_gap - fw, -h}, {top, center - half_gap, h}},                        // left finger
      {{bottom, center + half_gap, -h}, {top, center + half_gap + fw, h}},                        // right finger
      {{bottom - hand.palm_thickness_m, center - half_gap - fw, -h}, {bottom, center + half_gap + fw, h}},  // palm
  };
  // Table: the top face is z = 0 of the base frame; any box corner below it collides.
  for (const Box& b : boxes)
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner_hand(k & 1 ? b.hi[0] : b.lo[0], k & 2 ? b.hi[1] : b.lo[1], k & 4 ? b.hi[2] : b.lo[2]);
      if ((s + R * corner_hand).z() < 0.0) out.collides = true;
    }
  const Box closing{{bottom, center - half_gap, -h}, {top, center + half_gap, h}};
  std::vector<float> cx, cy, cz, cnx, cny, cnz;
  std::vector<int32_t> cobj;
  const std::size_t n = near.empty() ? cloud.x.size() : near.size();
  for (std::size_t k = 0; k < n; ++k) {
    const uint32_t i = near.empty() ? static_cast<uint32_t>(k) : near[k];
    const Vec3 d(cloud.x[i] - s.x(), cloud.y[i] - s.y(), cloud.z[i] - s.z());
    const double x = R.col(0).dot(d), y = R.col(1).dot(d), z = R.col(2).dot(d);
    if (!out.collides)
      for (const Box& b : boxes)
        if (b.ContainsOpen(x, y, z)) out.collides = true;
    if (closing.ContainsOpen(x, y, z)) {
      const Vec3 nw(cloud.nx[i], cloud.ny[i], cloud.nz[i]);
      cx.push_back(static_cast<float>(x));
      cy.push_back(static_cast<float>(y));
      cz.push_back(static_cast<float>(z));
      cnx.push_back(static_cast<float>(R.col(0).dot(nw)));
      cny.push_back(static_cast<float>(R.col(1).dot(nw)));
      cnz.push_back(static_cast<float>(R.col(2).dot(nw)));
      cobj.push_back(cloud.object[i]);
    }
  }
  out.closing_points = static_cast<uint32_t>(cx.size());
  if (!cx.empty()) {
    out.antipodal = AntipodalGrasp(antipodal, cx.data(), cy.data(), cz.data(), cnx.data(), cny.data(), cnz.data(),
                                   cx.size());
    // The grasped object: the one with most closing-region points (ties: lowest index).
    std::vector<uint32_t> votes;
    for (int32_t o : cobj) {
      if (static_cast<std::size_t>(o) >= votes.size()) votes.resize(static_cast<std::size_t>(o) + 1, 0);
      ++votes[static_cast<std::size_t>(o)];
    }
    out.object = static_cast<int32_t>(std::max_element(votes.begin(), votes.end()) - votes.begin());
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The driver

namespace {

struct ModeRun {
  ExampleMode mode;
  PlannerConfig cfg;
};

struct SceneStats {
  std::size_t seen = 0, positive = 0, colliding = 0;
};

// Generates every example of one scene into the writer.
SceneStats GenerateScene(const DatagenConfig& config, const std::vector<ModeRun>& modes,
                         const std::vector<SceneObject>& meshes, uint32_t scene_id, const Executor& exec,
                         ShardWriter& writer) {
  SceneStats stats;
  bool isolated = false;
  const Scene scene = MakeDatagenScene(config, scene_id, meshes, &isolated);
  const uint64_t seed = config.seed;

  // Camera: random view of the pile centre.
  CameraConfig cam_cfg;
  cam_cfg.pose.azimuth_rad = 2 * std::numbers::pi * RandomUniform(seed, scene_id, kDrawAzimuth);
  cam_cfg.pose.elevation_rad = Lerp(config.camera_min_elevation_rad, config.camera_max_elevation_rad,
                                    RandomUniform(seed, scene_id, kDrawElevation));
  cam_cfg.pose.distance_m =
      Lerp(config.camera_min_distance_m, config.camera_max_distance_m, RandomUniform(seed, scene_id, kDrawDistance));
  cam_cfg.pose.target_x_m = config.scene.centre_x_m + Lerp(-0.03, 0.03, RandomUniform(seed, scene_id, kDrawTargetX));
  cam_cfg.pose.target_y_m = config.scene.centre_y_m + Lerp(-0.03, 0.03, RandomUniform(seed, scene_id, kDrawTargetY));
  const Camera camera = MakeCamera(cam_cfg);
  const RenderResult render = Render(scene, camera, RandomBits(seed, scene_id, kDrawRender), exec);

  // Ground truth: dense full-surface samples and an index over them.
  const LabelCloud truth = SampleSceneSurfaces(scene, config.label_spacing_m, RandomBits(seed, scene_id, kDrawLabelSamples));
  SpatialIndex truth_index;
  if (!truth.x.empty()) truth_index.Build(truth.x.data(), truth.y.data(), truth.z.data(), truth.x.size(), 0.01f);

  for (const ModeRun& m : modes) {
    const PlannerConfig& pc = m.cfg;
    Cloud cloud = render.cloud;
    if (cloud.size() < 10) continue;
    PreprocessWorkspace pre;
    pre.Reserve(pc.preprocess, cloud.size(), exec.threads());
    const PreprocessResult pr = Preprocess(cloud, pc.preprocess, exec, pre);
    if (cloud.size() < 10 || !cloud.has_normals()) continue;
    SupportPlane plane;
    plane.valid = pr.plane.found;
    plane.normal_up = pr.plane.normal;
    plane.offset_m = pr.plane.offset_m;

    CandidateWorkspace cws;
    cws.Reserve(pc.candidates, cloud.size(), exec.threads());
    CandidateBatch batch;
    batch.Reserve(pc.candidates.max_candidates());
    const uint64_t cand_seed = RandomBits(seed, scene_id, kDrawCandidates + 16 * static_cast<uint64_t>(m.mode));
    GenerateCandidates(pc.candidates, cloud.view(), plane, cand_seed, exec, cws, batch);

    // Label every valid candidate against the full geometry (index-keyed slots).
    const std::size_t nc = batch.size;
    std::vector<GroundTruthLabel> labels(nc);
    exec.ForEach(nc, 16, [&](std::size_t b, std::size_t e) {
      std::vector<uint32_t> near;
      for (std::size_t i = b; i < e; ++i) {
        if (!batch.valid(i)) continue;
        const Vec3 s = batch.sample(i);
        const double reach = HandReach(pc.candidates.gripper.hand, batch.bottom_m[i], batch.top_m[i], batch.center_m[i]);
        near.clear();
        if (!truth.x.empty()) truth_index.RadiusSearch(s.cast<float>(), static_cast<float>(reach), near);
        if (near.empty()) {
          // Nothing of the objects nearby: only the table can collide; no antipodal contact.
          GroundTruthLabel g;
          const std::vector<uint32_t> none;
          LabelCloud empty;
          g = LabelHand(empty, none, batch.rotation(i), s, batch.bottom_m[i], batch.top_m[i], batch.center_m[i],
                        pc.candidates.gripper.hand, config.antipodal);
          labels[i] = g;
          continue;
        }
        labels[i] = LabelHand(truth, near, batch.rotation(i), s, batch.bottom_m[i], batch.top_m[i], batch.center_m[i],
                              pc.candidates.gripper.hand, config.antipodal);
      }
    });

    // Class-balanced subset: a seeded order, positives first up to half, negatives fill.
    std::vector<std::pair<uint64_t, uint32_t>> pos, neg;
    for (std::size_t i = 0; i < nc; ++i) {
      if (!batch.valid(i)) continue;
      ++stats.seen;
      stats.positive += labels[i].positive();
      stats.colliding += labels[i].collides;
      const uint64_t key = RandomBits(seed ^ (static_cast<uint64_t>(m.mode) << 40), scene_id * 1000003ull + i, kDrawSubset);
      (labels[i].positive() ? pos : neg).push_back({key, static_cast<uint32_t>(i)});
    }
    std::sort(pos.begin(), pos.end());
    std::sort(neg.begin(), neg.end());
    const std::size_t cap = static_cast<std::size_t>(config.max_per_scene);
    std::size_t take_pos = std::min(pos.size(), cap / 2);
    const std::size_t take_neg = std::min(neg.size(), cap - take_pos);
    take_pos = std::min(pos.size(), cap - take_neg);
    std::vector<uint32_t> chosen;
    for (std::size_t k = 0; k < take_pos; ++k) chosen.push_back(pos[k].second);
    for (std::size_t k = 0; k < take_neg; ++k) chosen.push_back(neg[k].second);
    std::sort(chosen.begin(), chosen.end());  // grid order
    if (chosen.empty()) continue;

    // Image neighbourhoods exactly as the Planner: per sample, radius image_neighbourhood_m,
    // nearest first, over the preprocessed cloud.
    SpatialIndex index;
    index.Build(cloud.view(), 0.02f);
    uint32_t rows = 0;
    for (uint32_t i : chosen) rows = std::max(rows, batch.sample_index[i] + 1);
    std::vector<uint32_t> offsets{0}, indices, tmp;
    std::vector<uint8_t> used(rows, 0);
    std::vector<std::size_t> first_of(rows, 0);
    for (uint32_t i : chosen)
      if (!used[batch.sample_index[i]]) { used[batch.sample_index[i]] = 1; first_of[batch.sample_index[i]] = i; }
    for (uint32_t r = 0; r < rows; ++r) {
      if (used[r]) {
        tmp.clear();
        index.RadiusSearch(batch.sample(first_of[r]).cast<float>(), static_cast<float>(pc.image_neighbourhood_m), tmp,
                           /*sort_by_distance=*/true);
        indices.insert(indices.end(), tmp.begin(), tmp.end());
      }
      offsets.push_back(static_cast<uint32_t>(indices.size()));
    }
    std::vector<HandPose> poses;
    for (uint32_t i : chosen) {
      HandPose p = HandPoseFromBatch(batch, i);
      poses.push_back(p);
      if (config.twins) {
        // HCR'18 / GPD hands are symmetric under a half turn about the approach: the same grasp.
        p.R.col(1) = -p.R.col(1);
        p.R.col(2) = -p.R.col(2);
        p.center_m = -p.center_m;
        poses.push_back(p);
      }
    }
    EncoderInputs in;
    in.cloud = cloud.view();
    in.neighbours = {offsets, indices};
    in.viewpoint = cloud.viewpoints.empty() ? camera.origin_base() : cloud.viewpoints[0].cast<double>();
    EncoderWorkspace ews(pc.encoder, std::max(1, exec.threads()));
    ews.ReserveCandidates(poses.size(), rows);
    ImageBatch images;
    images.Reserve(poses.size());
    EncodeImages(in, std::span<const HandPose>(poses), pc.encoder, ews, exec, images);

    std::size_t k = 0;
    for (uint32_t i : chosen) {
      const GroundTruthLabel& g = labels[i];
      for (int twin = 0; twin <= (config.twins ? 1 : 0); ++twin, ++k) {
        const HandPose& p = poses[k];
        ExampleMeta meta;
        meta.scene_id = scene_id;
        meta.object_id = g.object < 0 ? -1
                         : meshes.empty()
                             ? static_cast<int32_t>(scene_id * 16u + static_cast<uint32_t>(g.object))
                             : static_cast<int32_t>(std::find_if(meshes.begin(), meshes.end(),
                                                                 [&](const SceneObject& o) {
                                                                   return o.source == scene.objects[static_cast<std::size_t>(g.object)].source;
                                                                 }) - meshes.begin());
        meta.mode = static_cast<uint8_t>(m.mode);
        meta.label = g.positive() ? 1 : 0;
        meta.flags = static_cast<uint8_t>((g.antipodal != AntipodalLabel::kNone ? example::kHalfAntipodal : 0) |
                                          (g.antipodal == AntipodalLabel::kFull ? example::kFullAntipodal : 0) |
                                          (g.collides ? example::kCollides : 0) | (twin ? example::kTwin : 0) |
                                          ((batch.flags[i] & cand::kProjected) ? example::kProjected : 0));
        meta.scene_kind = isolated ? 0 : 1;
        for (int r = 0; r < 3; ++r) meta.sample[r] = static_cast<float>(p.sample[r]);
        for (int c = 0; c < 3; ++c)
          for (int r = 0; r < 3; ++r) meta.rotation[3 * c + r] = static_cast<float>(p.R(r, c));
        meta.bottom_m = batch.bottom_m[i];
        meta.top_m = batch.top_m[i];
        meta.center_m = static_cast<float>(p.center_m);
        meta.width_m = batch.width_m[i];
        meta.depth_m = batch.depth_m[i];
        meta.closing_points = g.closing_points;
        meta.candidate_index = i;
        writer.Add(images.image(k), meta);
      }
    }
  }
  return stats;
}

}  // namespace

DatagenSummary RunDatagen(const DatagenConfig& config, const std::string& out_dir, int shard_index, int shard_count,
                          const std::string& git_commit, const DatagenProgressFn& progress) {
  config.Validate("datagen.");
  TONGS_CHECK(shard_count >= 1 && shard_index >= 0 && shard_index < shard_count,
              "--shard K/N needs 0 <= K < N, got ", shard_index, "/", shard_count);
  const std::vector<SceneObject> meshes =
      config.objects_dir.empty() ? std::vector<SceneObject>{} : LoadObjectDirectory(config.objects_dir, config.mesh_scale);
  std::vector<ModeRun> modes;
  for (Mode mode : {Mode::kGpd, Mode::kImproved}) {
    if ((mode == Mode::kGpd && !config.mode_gpd) || (mode == Mode::kImproved && !config.mode_improved)) continue;
    PlannerConfig pc = PlannerConfig::ForMode(mode);
    pc.candidates.gripper = config.gripper;
    pc.candidates.sampler.num_samples = config.num_samples;
    pc.threads = config.threads;
    pc.Validate();
    modes.push_back({mode == Mode::kGpd ? ExampleMode::kGpd : ExampleMode::kImproved, pc});
  }
  const Executor exec(config.threads == 1 ? Backend::kSerial : Backend::kTbb, config.threads);
  const uint64_t hash = config.Hash();
  const int num_shards = config.num_shards();

  DatagenSummary summary;
  DatagenProgress& pg = summary.progress;
  std::vector<int> mine;
  for (int k = shard_index; k < num_shards; k += shard_count) mine.push_back(k);
  pg.shards_total = static_cast<int>(mine.size());
  for (int k : mine) {
    const int first = k * config.scenes_per_shard;
    pg.scenes_total += std::min(config.num_scenes, first + config.scenes_per_shard) - first;
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  for (int k : mine) {
    const int first = k * config.scenes_per_shard;
    const int last = std::min(config.num_scenes, first + config.scenes_per_shard);
    if (ShardComplete(out_dir, k, hash)) {
      ++pg.shards_skipped;
      ++pg.shards_done;
      pg.scenes_done += last - first;
      pg.seconds = elapsed();
      if (progress) progress(pg);
      continue;
    }
    ShardWriter writer(out_dir, k, hash);
    SceneStats shard_stats;
    for (int sc = first; sc < last; ++sc) {
      const SceneStats s = GenerateScene(config, modes, meshes, static_cast<uint32_t>(sc), exec, writer);
      shard_stats.seen += s.seen;
      shard_stats.positive += s.positive;
      shard_stats.colliding += s.colliding;
      ++pg.scenes_done;
      pg.seconds = elapsed();
      if (progress) progress(pg);
    }
    summary.candidates_seen += shard_stats.seen;
    summary.candidates_positive += shard_stats.positive;
    summary.candidates_colliding += shard_stats.colliding;
    pg.examples += writer.count();
    pg.positives += writer.positives();
    std::ostringstream extra;
    extra << "\"scenes\": [" << first << ", " << last << "], \"candidates_seen\": " << shard_stats.seen
          << ", \"candidates_positive\": " << shard_stats.positive
          << ", \"candidates_colliding\": " << shard_stats.colliding;
    writer.Finish(extra.str());
    ++pg.shards_done;
    pg.seconds = elapsed();
    if (progress) progress(pg);
  }
  std::ostringstream header;
  char hash_str[24];
  std::snprintf(hash_str, sizeof hash_str, "%016llx", static_cast<unsigned long long>(hash));
  header << "\"seed\": " << config.seed << ",\n  \"config_hash\": \"" << hash_str << "\",\n  \"git_commit\": "
         << JsonQuote(git_commit) << ",\n  \"objects\": "
         << JsonQuote(config.objects_dir.empty() ? "procedural primitives (sim/scene.h MakeDemoScene)" : config.objects_dir)
         << ",\n  \"object_ids\": " << JsonQuote(meshes.empty() ? "instance (scene_id * 16 + index)" : "mesh index")
         << ",\n  \"meshes\": [";
  for (std::size_t i = 0; i < meshes.size(); ++i)
    header << (i ? ", " : "") << JsonQuote(fs::path(meshes[i].source).filename().string());
  header << "],\n  \"config\": " << config.ToJson();
  summary.dataset = WriteManifest(out_dir, num_shards, header.str());
  return summary;
}

}  // namespace tongs
