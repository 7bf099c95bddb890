// Shared plumbing of the subcommands: config from flags, input loading, result output.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "cli.h"
#include "draw.h"
#include "engine/planner.h"
#include "geometry/cloud.h"

namespace tongs::cli {

/// The effective config: --config YAML (its `mode` selects the defaults), then --mode (re-derives
/// the defaults of that mode under the same YAML), then --samples/--threads/--seed.
PlannerConfig ConfigFromFlags(const CommonFlags& f);

/// What detect/bench run on: a file (--input) or the embedded demo scene.
struct Input {
  Cloud cloud;                    ///< base frame
  std::string name;               ///< file name or "demo scene (seed N)"
  std::optional<ViewCamera> camera;  ///< the real camera when known (demo scene, depth images)
};

/// Flags for depth-image inputs (shared by detect and bench).
struct DepthFlags {
  std::vector<double> intrinsics;     ///< fx fy cx cy [px]
  std::vector<double> T_base_camera;  ///< x y z qw qx qy qz
  double depth_scale_m = 0.001;       ///< metres per 16-bit PNG count
};
void AddDepthFlags(CLI::App& sub, DepthFlags& d);

Input LoadInput(const CommonFlags& f, const DepthFlags& d);

Observation ObservationOf(const Input& in);

/// grasps.json (schema in README.md). Deterministic: no timings, no thread count.
void WriteGraspsJson(const std::string& path, const Input& in, const PlannerConfig& cfg, const Result& r);

/// A whole file as bytes; throws tongs::Error(kIo) naming the file when it cannot be read.
std::string ReadText(const std::string& path);
/// Writes (replaces) a file; throws tongs::Error(kIo) naming the file on failure.
void WriteText(const std::string& path, const std::string& text);

/// Creates the directory (and parents); throws tongs::Error(kIo) on failure.
void MakeDirs(const std::string& dir);

/// A one-line progress bar with ETA on stderr (silent when stderr is not a terminal and
/// TONGS_PROGRESS is unset, so CI logs stay readable).
class Progress {
 public:
  Progress(std::string label, std::size_t total);
  void Update(std::size_t done);
  void Finish();

 private:
  std::string label_;
  std::size_t total_;
  bool enabled_;
  double start_s_;
  double last_s_ = -1;
};

}  // namespace tongs::cli
