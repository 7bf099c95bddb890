// tongs config: prints the effective config (defaults of the mode, then --config, then flags).
#include <cstdio>

#include "common.h"

namespace tongs::cli {
namespace {

Command RegisterConfig(CLI::App& root, CommonFlags& f) {
  static bool dump = false;
  CLI::App* sub = root.add_subcommand("config", "Validate a config and print the effective values");
  AddCommonFlags(*sub, f, kConfig | kMode | kSamples | kThreads | kSeed);
  sub->add_flag("--dump", dump, "Print the effective config as YAML");
  return {sub, [&f] {
            const PlannerConfig cfg = ConfigFromFlags(f);
            if (dump)
              std::fputs(DumpConfig(cfg).c_str(), stdout);
            else
              std::printf("config ok (mode %s)\n", EnumName(kModeNames, cfg.mode).data());
            return 0;
          }};
}

const Register kRegister(RegisterConfig);

}  // namespace
}  // namespace tongs::cli
