// Fuzz check functions, one per input surface (issue #10). Each takes the raw bytes a user or a
// peer could hand the product, feeds them to the same code the product calls, and checks the
// contract: a reader returns a valid result (a Cloud with finite points and consistent counts, a
// config that validates and round-trips, weights that validate) or reports a clear error
// (tongs::Error with kIo / kInvalidInput; a RobotError for peers). Anything else — another
// exception, a broken invariant — is a finding: Finding() prints it and calls std::abort(), so
// libFuzzer saves the input and the GoogleTest replay (tests/fuzz) fails on it. Crashes and
// sanitizer reports are findings by themselves.
//
// The functions are plain C++: the libFuzzer drivers (fuzz/driver.cc, clang only) call them, and
// so does tests/fuzz/regressions_test.cc under any compiler, on every file in fuzz/regressions/.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace tongs::fuzz {

/// Returns true when the input was accepted (parsed / the session completed), false when it was
/// rejected with a clear error; a broken contract aborts. libFuzzer ignores the result, the tests
/// use it to show that well-formed inputs are accepted.
using CheckFn = bool (*)(const uint8_t* data, size_t size);

// Clouds (geometry/io/cloud_io.h ReadCloud, as `tongs detect --input` calls it).
bool FuzzPcd(const uint8_t* data, size_t size);       ///< bytes = a .pcd file (all encodings)
bool FuzzPly(const uint8_t* data, size_t size);       ///< bytes = a .ply file
bool FuzzDepthPng(const uint8_t* data, size_t size);  ///< bytes = a 16-bit depth .png, fixed intrinsics
bool FuzzDepthNpy(const uint8_t* data, size_t size);  ///< bytes = a depth .npy, fixed intrinsics
// Config and model files.
bool FuzzConfigYaml(const uint8_t* data, size_t size);  ///< engine ParseConfig + dump round trip
bool FuzzWeights(const uint8_t* data, size_t size);     ///< nn ParseWeights (LoadWeightFile's parser)
bool FuzzGraspJson(const uint8_t* data, size_t size);   ///< robot ParseGraspsJson (`tongs pick --grasp-json`)
bool FuzzEvalRecord(const uint8_t* data, size_t size);  ///< sim eval records: attempts/rounds JSONL, run config
// Robot peers: bytes = what the controller / gripper sends, played by a loopback peer to the
// real client classes (RtdeClient, DashboardClient, RobotiqGripper over libmodbus) or, for the
// primary/secondary stream, framed as ScriptClient frames it and given to primary::ParsePackage.
bool FuzzRtde(const uint8_t* data, size_t size);
bool FuzzDashboard(const uint8_t* data, size_t size);
bool FuzzPrimary(const uint8_t* data, size_t size);
bool FuzzModbus(const uint8_t* data, size_t size);

struct Target {
  const char* name;  ///< "pcd": binary fuzz_pcd, corpus dir, fuzz/regressions/pcd/
  CheckFn fn;
};
/// Every target, in the order scripts/fuzz runs them.
std::span<const Target> Targets();
/// nullptr when no target has that name.
CheckFn FindTarget(std::string_view name);

/// Reports a broken contract and aborts (never returns).
[[noreturn]] void Finding(std::string_view target, std::string_view what);

}  // namespace tongs::fuzz
