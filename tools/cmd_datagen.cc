// tongs datagen: simulated scenes -> candidates of both modes -> labelled 15-channel images in a
// sharded, resumable dataset (sim/datagen.h; format in docs/training.md).
//
//   tongs datagen --out data/train                       # procedural primitives, default size
//   tongs datagen --out data/train --shard 0/4           # one of 4 processes (any order, resumable)
//   tongs datagen --config my_gripper.yaml --out data/g  # candidates + labels with your hand
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>

#include "common.h"
#include "engine/config_yaml.h"
#include "geometry/error.h"
#include "sim/datagen.h"

namespace tongs::cli {
namespace {

// The commit of the source tree this binary was built from (recorded in the manifest); empty
// when git or the tree is unavailable. The tree is found from this file's compile-time path.
std::string GitCommit() {
  const std::string src = std::filesystem::path(__FILE__).parent_path().parent_path().string();
  const std::string cmd = "git -C '" + src + "' rev-parse HEAD 2>/dev/null";
  std::FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {};
  char buf[128] = {};
  const bool ok = std::fgets(buf, sizeof buf, p) != nullptr;
  pclose(p);
  std::string s = ok ? buf : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
  return s;
}

struct DatagenFlags {
  std::string datagen_config;
  std::string objects;
  std::optional<double> mesh_scale;
  std::optional<int> scenes, scenes_per_shard, max_per_scene;
  std::optional<double> isolated_fraction;
  std::string shard = "0/1";
  std::string modes = "gpd,improved";
  bool no_twins = false;
};

int RunDatagen(const CommonFlags& f, const DatagenFlags& d) {
  DatagenConfig cfg;
  if (!d.datagen_config.empty()) config::ReadYaml(ReadText(d.datagen_config), cfg, d.datagen_config);
  // The gripper of a planner config (--config, the file `tongs detect` uses) drives candidates
  // and labels, so one file retrains the model for another hand.
  if (!f.config.empty()) cfg.gripper = LoadConfigFile(f.config).candidates.gripper;
  if (!d.objects.empty()) cfg.objects_dir = d.objects;
  if (d.mesh_scale) cfg.mesh_scale = *d.mesh_scale;
  if (d.scenes) cfg.num_scenes = *d.scenes;
  if (d.scenes_per_shard) cfg.scenes_per_shard = *d.scenes_per_shard;
  if (d.max_per_scene) cfg.max_per_scene = *d.max_per_scene;
  if (d.isolated_fraction) cfg.isolated_fraction = *d.isolated_fraction;
  if (f.samples) cfg.num_samples = *f.samples;
  if (f.threads) cfg.threads = *f.threads;
  if (f.seed) cfg.seed = *f.seed;
  if (d.no_twins) cfg.twins = false;
  cfg.mode_gpd = d.modes.find("gpd") != std::string::npos;
  cfg.mode_improved = d.modes.find("improved") != std::string::npos;
  int k = 0, n = 1;
  if (std::sscanf(d.shard.c_str(), "%d/%d", &k, &n) != 2 || n < 1 || k < 0 || k >= n)
    throw InvalidInput("--shard must be K/N with 0 <= K < N, got '", d.shard, "'");
  cfg.Validate("datagen.");

  Progress bar("datagen", 1);
  bool bar_sized = false;
  const DatagenSummary s = tongs::RunDatagen(cfg, f.out, k, n, GitCommit(), [&](const DatagenProgress& p) {
    if (!bar_sized) {
      bar = Progress("datagen", static_cast<std::size_t>(std::max(1, p.scenes_total)));
      bar_sized = true;
    }
    bar.Update(static_cast<std::size_t>(p.scenes_done));
  });
  bar.Finish();
  const DatagenProgress& p = s.progress;
  if (f.json) {
    nlohmann::json j;
    j["out"] = f.out;
    j["shard"] = d.shard;
    j["shards_done"] = p.shards_done;
    j["shards_skipped"] = p.shards_skipped;
    j["scenes"] = p.scenes_done;
    j["examples"] = p.examples;
    j["positives"] = p.positives;
    j["candidates_seen"] = s.candidates_seen;
    j["candidates_positive"] = s.candidates_positive;
    j["candidates_colliding"] = s.candidates_colliding;
    j["dataset_examples"] = s.dataset.count;
    j["dataset_positives"] = s.dataset.positives;
    j["dataset_complete"] = static_cast<int>(s.dataset.complete_shards.size()) == s.dataset.num_shards;
    j["seconds"] = p.seconds;
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("tongs datagen: %d shard(s) of %s (%d skipped as complete), %d scenes, %zu examples (%zu positive) "
              "in %.1f s\n",
              p.shards_done, f.out.c_str(), p.shards_skipped, p.scenes_done, p.examples, p.positives, p.seconds);
  std::printf("  candidates labelled: %zu, positive %zu, colliding with the full meshes %zu\n", s.candidates_seen,
              s.candidates_positive, s.candidates_colliding);
  std::printf("  dataset: %zu/%d shards complete, %zu examples (%zu positive); manifest %s/manifest.json\n",
              s.dataset.complete_shards.size(), s.dataset.num_shards, s.dataset.count, s.dataset.positives,
              f.out.c_str());
  return 0;
}

Command RegisterDatagen(CLI::App& root, CommonFlags& flags) {
  static DatagenFlags d;
  CLI::App* sub = root.add_subcommand("datagen", "Generate labelled training images from simulated scenes");
  AddCommonFlags(*sub, flags, kConfig | kOut | kSamples | kThreads | kSeed | kJson);
  sub->add_option("--datagen-config", d.datagen_config, "YAML with DatagenConfig fields (sim/datagen.h)")
      ->check(CLI::ExistingFile);
  sub->add_option("--objects", d.objects, "Mesh directory (.obj/.stl/.ply); default: procedural primitives");
  sub->add_option("--mesh-scale", d.mesh_scale, "Scale of the mesh files to metres");
  sub->add_option("--scenes", d.scenes, "Scenes in the dataset")->check(CLI::PositiveNumber);
  sub->add_option("--scenes-per-shard", d.scenes_per_shard, "Scenes per shard")->check(CLI::PositiveNumber);
  sub->add_option("--max-per-scene", d.max_per_scene, "Kept candidates per scene and mode")->check(CLI::PositiveNumber);
  sub->add_option("--isolated-fraction", d.isolated_fraction, "Share of single-object scenes")->check(CLI::Range(0.0, 1.0));
  sub->add_option("--shard", d.shard, "K/N: generate shards k with k % N == K")->capture_default_str();
  sub->add_option("--modes", d.modes, "Candidate modes: gpd, improved or both")->capture_default_str();
  sub->add_flag("--no-twins", d.no_twins, "Do not store the symmetric twin of each candidate");
  return {sub, [&flags] { return RunDatagen(flags, d); }};
}

const Register kRegisterDatagen(RegisterDatagen);

}  // namespace
}  // namespace tongs::cli
