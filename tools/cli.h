// Shared pieces of the tongs CLI: the flags every subcommand understands, registration of
// subcommands (one file each: cmd_<name>.cc), and the exit-code convention
// (0 success, 1 runtime failure, 2 bad input or usage; one line on stderr naming the cause).
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace tongs::cli {

struct CommonFlags {
  std::string config;                 ///< --config FILE (YAML)
  std::string input;                  ///< --input FILE (PCD, PLY, PNG/NPY depth); empty: demo scene
  std::string out = "out";            ///< --out DIR
  std::optional<std::string> mode;    ///< --mode gpd|improved
  std::optional<std::string> precision;  ///< --precision auto|fp32|int8|int8_full|fp32_winograd (with --mode)
  std::optional<int> samples;         ///< --samples N
  std::optional<int> threads;         ///< --threads N
  std::optional<uint64_t> seed;       ///< --seed N
  std::optional<double> deadline_ms;  ///< --deadline-ms X
  bool json = false;                  ///< --json: machine-readable summary on stdout
};

/// Which of the shared flags a subcommand takes.
enum Flag : unsigned {
  kConfig = 1, kInput = 2, kOut = 4, kMode = 8, kSamples = 16, kThreads = 32, kSeed = 64,
  kDeadline = 128, kJson = 256, kAll = 511,
};

void AddCommonFlags(CLI::App& sub, CommonFlags& f, unsigned which);

/// A subcommand: its registration adds flags and returns the function that runs it.
using Run = std::function<int()>;
struct Command {
  CLI::App* app;
  Run run;
};

/// Registration functions, one per cmd_<name>.cc.
using Registrar = Command (*)(CLI::App& root, CommonFlags& flags);
std::vector<Registrar>& Registry();
struct Register {
  explicit Register(Registrar r) { Registry().push_back(r); }
};

}  // namespace tongs::cli
