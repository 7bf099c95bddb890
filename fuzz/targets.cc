#include "fuzz/targets.h"

#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "fuzz/check_common.h"

namespace tongs::fuzz {

namespace {
constexpr std::array<Target, 12> kTargets{{
    {"pcd", FuzzPcd},
    {"ply", FuzzPly},
    {"depth_png", FuzzDepthPng},
    {"depth_npy", FuzzDepthNpy},
    {"config_yaml", FuzzConfigYaml},
    {"weights", FuzzWeights},
    {"grasp_json", FuzzGraspJson},
    {"eval_record", FuzzEvalRecord},
    {"rtde", FuzzRtde},
    {"dashboard", FuzzDashboard},
    {"primary", FuzzPrimary},
    {"modbus", FuzzModbus},
}};
}  // namespace

std::span<const Target> Targets() { return kTargets; }

CheckFn FindTarget(std::string_view name) {
  for (const Target& t : kTargets)
    if (name == t.name) return t.fn;
  return nullptr;
}

void Finding(std::string_view target, std::string_view what) {
  std::fprintf(stderr, "\n==tongs-fuzz== FINDING in target '%.*s': %.*s\n", static_cast<int>(target.size()),
               target.data(), static_cast<int>(what.size()), what.data());
  std::fflush(stderr);
  std::abort();
}

namespace detail {
namespace {
std::string& ScratchDir() {
  static std::string d;
  return d;
}
}  // namespace

std::string ScratchFile(std::string_view name, const uint8_t* data, size_t size) {
  // One directory per process: parallel ctest runs and fuzz jobs never share a file.
  static const std::string dir = [] {
    namespace fs = std::filesystem;
    const fs::path base = fs::exists("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    const fs::path d = base / ("tongs-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(d);
    ScratchDir() = d.string();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(ScratchDir(), ec);
    });
    return d.string();
  }();
  const std::string path = dir + "/" + std::string(name);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) Finding(name, "cannot create scratch file " + path);
  if (size > 0 && std::fwrite(data, 1, size, f) != size) Finding(name, "cannot write scratch file " + path);
  std::fclose(f);
  return path;
}

void ExpectInputError(std::string_view target, const Error& e) {
  if (e.code() != ErrorCode::kIo && e.code() != ErrorCode::kInvalidInput)
    Finding(target, std::string("tongs::Error with unexpected code ") + std::to_string(static_cast<int>(e.code())) +
                        ": " + e.what());
  const std::string_view what = e.what();
  if (what.empty()) Finding(target, "tongs::Error with an empty message");
}

}  // namespace detail
}  // namespace tongs::fuzz
