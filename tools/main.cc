// tongs: grasp detection, benchmarking, evaluation, training data, and robot picking.
#include <cstdio>
#include <exception>

#include "cli.h"
#include "geometry/error.h"

namespace tongs::cli {

std::vector<Registrar>& Registry() {
  static std::vector<Registrar> r;
  return r;
}

void AddCommonFlags(CLI::App& sub, CommonFlags& f, unsigned which) {
  if (which & kConfig) sub.add_option("--config", f.config, "YAML config file (see `tongs config --dump`)")->check(CLI::ExistingFile);
  if (which & kInput) sub.add_option("--input", f.input, "Input cloud: .pcd, .ply, depth .png (mm) or .npy (m); default: the embedded demo scene");
  if (which & kOut) sub.add_option("--out", f.out, "Output directory")->capture_default_str();
  if (which & kMode) sub.add_option("--mode", f.mode, "Pipeline mode")->check(CLI::IsMember({"gpd", "improved"}));
  if (which & kMode)
    sub.add_option("--precision", f.precision,
                   "Scoring arithmetic (model.precision): auto (default: int8_full with AVX-512 VNNI, else fp32_winograd), "
                   "fp32 (reference), int8, int8_full, fp32_winograd")
        ->check(CLI::IsMember({"auto", "fp32", "int8", "int8_full", "fp32_winograd"}));
  if (which & kSamples) sub.add_option("--samples", f.samples, "Number of samples")->check(CLI::Range(1, 1000000));
  if (which & kThreads) sub.add_option("--threads", f.threads, "Worker threads (1 = serial backend)")->check(CLI::Range(1, 1024));
  if (which & kSeed) sub.add_option("--seed", f.seed, "Random seed");
  if (which & kDeadline) sub.add_option("--deadline-ms", f.deadline_ms, "Deadline per plan() call [ms]")->check(CLI::PositiveNumber);
  if (which & kJson) sub.add_flag("--json", f.json, "Machine-readable summary on stdout");
}

}  // namespace tongs::cli

int main(int argc, char** argv) {
  using namespace tongs::cli;
  CLI::App app{"tongs: robust 6-DoF grasps for unknown objects in clutter (improved GPD, HCR'18)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "tongs 0.1.0");
  CommonFlags flags;
  std::vector<Command> commands;
  for (Registrar r : Registry()) commands.push_back(r(app, flags));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "tongs: %s\n", e.what());
    return 2;
  }
  try {
    for (auto& c : commands)
      if (c.app->parsed()) return c.run();
  } catch (const tongs::Error& e) {
    std::fprintf(stderr, "tongs: %s\n", e.what());
    // Bad input — invalid values, and unreadable, truncated or malformed files — is 2;
    // everything else (robot faults, runtime failures) is 1.
    return e.code() == tongs::ErrorCode::kInvalidInput || e.code() == tongs::ErrorCode::kIo ? 2 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tongs: %s\n", e.what());
    return 1;
  }
  return 2;
}
