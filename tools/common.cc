#include "common.h"

#include <nlohmann/json.hpp>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "kernels/candidate_batch.h"
#include "sim/render.h"

namespace tongs::cli {

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot read '", path, "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw IoError("cannot write '", path, "'");
}

namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

PlannerConfig ConfigFromFlags(const CommonFlags& f) {
  const std::string yaml = f.config.empty() ? std::string() : ReadText(f.config);
  const std::string source = f.config.empty() ? std::string("defaults") : f.config;
  Mode mode = Mode::kImproved;
  const Mode* force = nullptr;
  if (f.mode) {
    mode = *f.mode == "gpd" ? Mode::kGpd : Mode::kImproved;
    force = &mode;
  }
  PlannerConfig cfg = ParseConfig(yaml, source, force);
  if (f.samples) cfg.candidates.sampler.num_samples = *f.samples;
  if (f.threads) cfg.threads = *f.threads;
  if (f.seed) cfg.seed = *f.seed;
  if (f.precision) cfg.model.precision = *EnumFromName(kPrecisionNames, *f.precision);  // CLI11 checked it
  cfg.Validate();
  return cfg;
}

void AddDepthFlags(CLI::App& sub, DepthFlags& d) {
  sub.add_option("--intrinsics", d.intrinsics, "Depth images: fx fy cx cy [px]")->expected(4);
  sub.add_option("--T-base-camera", d.T_base_camera, "Camera pose in the base frame: x y z qw qx qy qz")
      ->expected(7);
  sub.add_option("--depth-scale", d.depth_scale_m, "Depth PNG: metres per count")->capture_default_str();
}

Input LoadInput(const CommonFlags& f, const DepthFlags& d) {
  Input in;
  Isometry3 T_base_camera = Isometry3::Identity();
  if (!d.T_base_camera.empty()) {
    const auto& t = d.T_base_camera;
    Quat q(t[3], t[4], t[5], t[6]);
    TONGS_CHECK(q.norm() > 1e-9, "--T-base-camera quaternion must be non-zero");
    T_base_camera.linear() = q.normalized().toRotationMatrix();
    T_base_camera.translation() = Vec3(t[0], t[1], t[2]);
  }
  if (f.input.empty()) {
    const uint64_t seed = f.seed.value_or(1);
    DemoFrame frame = MakeDemoFrame(seed);
    in.cloud = std::move(frame.render.cloud);
    in.name = "demo scene (seed " + std::to_string(seed) + ")";
    in.camera = ViewThrough(frame.render.intrinsics, frame.render.T_base_camera);
    return in;
  }
  const std::string ext = Lower(std::filesystem::path(f.input).extension().string());
  ReadOptions opt;
  opt.read_normals = false;  // the planner estimates normals itself (§3.1)
  opt.T_base_file = T_base_camera;
  if (ext == ".png" || ext == ".npy") {
    TONGS_CHECK(d.intrinsics.size() == 4, "depth image ", f.input, " needs --intrinsics fx fy cx cy");
    opt.intrinsics = {d.intrinsics[0], d.intrinsics[1], d.intrinsics[2], d.intrinsics[3]};
    opt.png_depth_scale_m = d.depth_scale_m;
  }
  in.cloud = ReadCloud(f.input, opt);
  in.name = std::filesystem::path(f.input).filename().string();
  if (ext == ".png" || ext == ".npy") {
    const DepthImage img = ReadDepthImage(f.input, d.depth_scale_m);
    const Intrinsics& k = opt.intrinsics;
    in.camera = ViewCamera{img.width, img.height, k.fx, k.fy, k.cx, k.cy, T_base_camera};
  }
  return in;
}

Observation ObservationOf(const Input& in) {
  Observation obs;
  obs.cloud = in.cloud.view();
  obs.viewpoint = in.cloud.viewpoints.empty() ? Vec3f::Zero() : in.cloud.viewpoints[0];
  return obs;
}

void WriteGraspsJson(const std::string& path, const Input& in, const PlannerConfig& cfg, const Result& r) {
  using nlohmann::json;
  json j;
  j["schema"] = "tongs.grasps/1";
  j["input"] = in.name;
  j["mode"] = std::string(EnumName(kModeNames, cfg.mode));
  j["seed"] = cfg.seed;
  j["samples"] = cfg.candidates.sampler.num_samples;
  j["partial"] = r.partial;
  j["stats"] = {{"points_in", r.stats.points_in},       {"points_kept", r.stats.points_kept},
                {"plane_found", r.stats.plane_found},   {"samples", r.stats.samples},
                {"candidates", r.stats.candidates},     {"projected", r.stats.projected},
                {"scored", r.stats.scored},             {"extra_scored", r.stats.extra_scored}};
  if (r.plane.valid)
    j["support_plane"] = {{"normal", {r.plane.normal_up.x(), r.plane.normal_up.y(), r.plane.normal_up.z()}},
                          {"offset_m", r.plane.offset_m}};
  json grasps = json::array();
  for (std::size_t k = 0; k < r.grasps.size(); ++k) {
    const Grasp& g = r.grasps[k];
    const Mat3 R = g.T_base_grasp.linear();
    const Vec3 t = g.T_base_grasp.translation();
    const Quat q(R);
    json m = json::array();
    for (int row = 0; row < 4; ++row)
      m.push_back({g.T_base_grasp.matrix()(row, 0), g.T_base_grasp.matrix()(row, 1), g.T_base_grasp.matrix()(row, 2),
                   g.T_base_grasp.matrix()(row, 3)});
    json flags = json::array();
    if (g.flags & cand::kProjected) flags.push_back("projected");
    if (g.flags & cand::kNeighbour) flags.push_back("neighbour");
    if (g.flags & cand::kClusterMean) flags.push_back("cluster_mean");
    if (g.flags & cand::kAntipodal) flags.push_back("antipodal");
    grasps.push_back({{"rank", k + 1},
                      {"score", g.score},
                      {"score_cnn", g.score_cnn},
                      {"score_cluster", g.score_cluster},
                      {"width_m", g.width_m},
                      {"depth_m", g.depth_m},
                      {"finger_length_m", g.finger_length_m},
                      {"position_m", {t.x(), t.y(), t.z()}},
                      {"approach", {R(0, 0), R(1, 0), R(2, 0)}},
                      {"binormal", {R(0, 1), R(1, 1), R(2, 1)}},
                      {"axis", {R(0, 2), R(1, 2), R(2, 2)}},
                      {"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                      {"T_base_grasp", m},
                      {"sample_m", {g.sample_base.x(), g.sample_base.y(), g.sample_base.z()}},
                      {"cluster", g.cluster},
                      {"flags", flags}});
  }
  j["grasps"] = grasps;
  std::ofstream out(path);
  if (!out) throw IoError("cannot write ", path);
  out << j.dump(2) << "\n";
  if (!out) throw IoError("cannot write ", path);
}

void MakeDirs(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw IoError("cannot create directory ", dir, ": ", ec.message());
}

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)), total_(total), enabled_(isatty(STDERR_FILENO) || std::getenv("TONGS_PROGRESS")),
      start_s_(NowSeconds()) {}

void Progress::Update(std::size_t done) {
  if (!enabled_) return;
  const double now = NowSeconds();
  if (done < total_ && now - last_s_ < 0.1) return;
  last_s_ = now;
  const double frac = total_ ? static_cast<double>(done) / static_cast<double>(total_) : 1.0;
  const int width = 30, fill = static_cast<int>(std::lround(frac * width));
  const double elapsed = now - start_s_;
  const double eta = done ? elapsed * (1.0 - frac) / frac : 0.0;
  std::fprintf(stderr, "\r%s [%.*s%*s] %zu/%zu  %.1fs elapsed, ETA %.1fs ", label_.c_str(), fill,
               "##############################", width - fill, "", done, total_, elapsed, eta);
  std::fflush(stderr);
}

void Progress::Finish() {
  if (!enabled_) return;
  Update(total_);
  std::fprintf(stderr, "\n");
}

}  // namespace tongs::cli
