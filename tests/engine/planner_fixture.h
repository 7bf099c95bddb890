// Shared by the Planner tests: a model that needs no trained file, and small inputs.
//
// GPD's 7 real LeNet parameter files from ../shared plus the documented deterministic
// substitute for the missing ip1_weights.bin (conformance README: xorshift32 from 0x2545F491,
// value = ((int32)(s >> 9) - 4194304) * 2^-29), written once per test process into a temp dir.
// Scores are meaningless as grasp quality but exercise the whole arithmetic; the tests check
// pipeline properties (determinism, allocation, deadlines, errors), not grasp quality.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "engine/planner.h"
#include "geometry/io/cloud_io.h"

namespace tongs::test {

inline std::string SharedDir() { return TONGS_SHARED_DIR; }

inline const std::string& SubstituteGpdParamsDir() {
  static const std::string dir = [] {
    namespace fs = std::filesystem;
    const fs::path d = fs::temp_directory_path() / ("tongs_gpd_params_" + std::to_string(::getpid()));
    fs::create_directories(d);
    for (const char* f : {"conv1_weights.bin", "conv1_biases.bin", "conv2_weights.bin", "conv2_biases.bin",
                          "ip1_biases.bin", "ip2_weights.bin", "ip2_biases.bin"})
      fs::copy_file(fs::path(SharedDir()) / "reference/gpd/lenet15" / f, d / f, fs::copy_options::overwrite_existing);
    std::vector<float> w(3'600'000);
    uint32_t s = 0x2545F491u;
    for (float& v : w) {
      s ^= s << 13;
      s ^= s >> 17;
      s ^= s << 5;
      v = static_cast<float>(static_cast<int32_t>(s >> 9) - 4194304) * 0x1.0p-29f;
    }
    std::ofstream out(d / "ip1_weights.bin", std::ios::binary);
    out.write(reinterpret_cast<const char*>(w.data()), static_cast<std::streamsize>(w.size() * sizeof(float)));
    return d.string();
  }();
  return dir;
}

/// A config for tests: the substitute model and few samples so that suites stay fast.
inline PlannerConfig TestConfig(Mode mode, int samples = 12, int threads = 1) {
  PlannerConfig c = PlannerConfig::ForMode(mode);
  c.model.gpd_params_dir = SubstituteGpdParamsDir();
  c.candidates.sampler.num_samples = samples;
  c.threads = threads;
  c.seed = 7;
  return c;
}

inline Cloud LoadSharedCloud(const std::string& name) {
  return ReadCloud(SharedDir() + "/data/clouds/" + name);
}

inline Observation ObservationOf(const Cloud& c) {
  return {c.view(), c.viewpoints.empty() ? Vec3f::Zero() : c.viewpoints[0]};
}

}  // namespace tongs::test
