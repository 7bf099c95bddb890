// Replays every committed fuzz finding (fuzz/regressions/<target>/*) through the same check
// function the libFuzzer binary runs, under the normal compiler: a regression aborts the test
// binary with the finding's message. Also feeds each target a few well-formed inputs built here
// from the product's own encoders, so a check that rejects valid data fails loudly.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz/targets.h"
#include "geometry/io/cloud_io.h"
#include "robot/ur/ur_protocol.h"
#include "sim/eval.h"

namespace tongs::fuzz {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

/// Runs a target on a well-formed input, which it must accept.
void Check(const char* target, const std::string& bytes) {
  const CheckFn fn = FindTarget(target);
  ASSERT_NE(fn, nullptr) << target;
  EXPECT_TRUE(fn(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size())) << target << " rejected a valid input";
}

TEST(FuzzRegressions, EveryCommittedInputPasses) {
  const fs::path root = fs::path(TONGS_SOURCE_DIR) / "fuzz" / "regressions";
  ASSERT_TRUE(fs::is_directory(root)) << root;
  size_t files = 0;
  for (const auto& dir : fs::directory_iterator(root)) {
    if (!dir.is_directory()) continue;
    const std::string name = dir.path().filename().string();
    const CheckFn fn = FindTarget(name);
    ASSERT_NE(fn, nullptr) << "fuzz/regressions/" << name << " names no target";
    for (const auto& f : fs::directory_iterator(dir.path())) {
      if (!f.is_regular_file()) continue;
      SCOPED_TRACE(f.path().string());
      const std::string bytes = ReadAll(f.path());
      (void)fn(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());  // accepted or rejected, never a finding
      ++files;
    }
  }
  RecordProperty("files", static_cast<int>(files));
  EXPECT_GT(files, 0u);
}

TEST(FuzzTargets, NamesAreUnique) {
  const auto t = Targets();
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(FindTarget(t[i].name), t[i].fn);
    for (size_t j = i + 1; j < t.size(); ++j) EXPECT_STRNE(t[i].name, t[j].name);
  }
  EXPECT_EQ(FindTarget("no_such_target"), nullptr);
}

TEST(FuzzTargets, EmptyAndGarbageInputsAreErrorsNotFindings) {
  for (const Target& t : Targets()) {
    SCOPED_TRACE(t.name);
    // An empty YAML document is the default config; every other surface rejects empty input.
    if (std::string_view(t.name) != "config_yaml") {
      EXPECT_FALSE(t.fn(nullptr, 0));
    }
    static constexpr char kJunk[] = "\x00\xff\x10garbage\n\n{[(\x93NUMPY";
    const std::string junk(kJunk, sizeof kJunk - 1);
    EXPECT_FALSE(t.fn(reinterpret_cast<const uint8_t*>(junk.data()), junk.size()));
  }
}

TEST(FuzzTargets, WellFormedCloudFilesPass) {
  // Small clouds written by the product's own writers, in every encoding.
  Cloud c(5);
  for (size_t i = 0; i < 5; ++i) {
    c.x[i] = 0.1f * static_cast<float>(i);
    c.y[i] = -0.2f;
    c.z[i] = 0.5f + 0.01f * static_cast<float>(i);
  }
  const fs::path dir = fs::temp_directory_path() / ("tongs-fuzz-test-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (PcdEncoding e : {PcdEncoding::kAscii, PcdEncoding::kBinary, PcdEncoding::kBinaryCompressed}) {
    WriteOptions o;
    o.pcd = e;
    WriteCloud(c, (dir / "c.pcd").string(), o);
    Check("pcd", ReadAll(dir / "c.pcd"));
  }
  for (PlyEncoding e : {PlyEncoding::kAscii, PlyEncoding::kBinaryLittleEndian}) {
    WriteOptions o;
    o.ply = e;
    WriteCloud(c, (dir / "c.ply").string(), o);
    Check("ply", ReadAll(dir / "c.ply"));
  }
  DepthImage d;
  d.width = 4;
  d.height = 3;
  d.depth_m.assign(12, 0.8f);
  d.depth_m[5] = 0.0f;  // a hole
  WriteDepthImage(d, (dir / "d.png").string());
  Check("depth_png", ReadAll(dir / "d.png"));
  WriteDepthImage(d, (dir / "d.npy").string());
  Check("depth_npy", ReadAll(dir / "d.npy"));
  fs::remove_all(dir);
}

TEST(FuzzTargets, WellFormedConfigAndGraspsPass) {
  Check("config_yaml", "mode: gpd\nseed: 7\n");
  Check("config_yaml", "{}");
  Check("grasp_json", R"({"grasps": [{"T_base_grasp": [[1,0,0,0.4],[0,1,0,0],[0,0,1,0.1],[0,0,0,1]], "width_m": 0.03}]})");
  Check("grasp_json", R"([{"position_m": [0.4, 0, 0.1], "approach": [0,0,-1], "binormal": [0,1,0], "axis": [1,0,0]}])");
  // Eval records as tongs eval writes them, and its run config.
  RunRecords run;
  run.attempts.resize(1);
  run.attempts[0].variant = "gpd";
  run.attempts[0].objects = {{"box_0", "procedural:box:0.05,0.03,0.04", 1.0, Isometry3::Identity()}};
  Check("eval_record", AttemptsJsonl(run));
  run.rounds.resize(2);
  Check("eval_record", RoundsJsonl(run));
  Check("eval_record", EvalConfigJson(EvalConfigFor(Protocol::kVgnPacked)));
}

TEST(FuzzTargets, WellFormedRobotStreamsPass) {
  namespace rtde = robot::ur::rtde;
  namespace primary = robot::ur::primary;
  // A controller's side of a whole RTDE session for Ur5Arm's recipes, then two data packages.
  std::string s = rtde::Encode(rtde::Type::kRequestProtocolVersion, std::string(1, '\x01'));
  s += rtde::Encode(rtde::Type::kGetUrcontrolVersion, std::string("\0\0\0\x05\0\0\0\x09\0\0\0\x04\0\0\0\0", 16));
  s += rtde::Encode(rtde::Type::kSetupOutputs, "\x01""DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,INT32,INT32");
  s += rtde::Encode(rtde::Type::kSetupInputs, "\x02""INT32");
  s += rtde::Encode(rtde::Type::kStart, std::string(1, '\x01'));
  const std::string values(8 + 48 + 48 + 4 * 5, '\0');
  s += rtde::EncodeData(1, values);
  s += rtde::EncodeData(1, values);
  Check("rtde", s);
  Check("dashboard",
      "Connected: Universal Robots Dashboard Server\nRobotmode: RUNNING\nSafetymode: NORMAL\n"
      "Starting program\nStopped\nURSoftware 5.9.4.0 (Jan 01 2021)\n");
  primary::RobotModeData m;
  m.power_on = true;
  m.robot_mode = 7;
  Check("primary", primary::EncodeVersionMessage(1, "URControl", 5, 9, 4, 0) +
                     primary::EncodeRobotState(primary::EncodeRobotModeData(m) +
                                               primary::EncodeJointData({0, -1, 1, 0, 0, 0}, {0, -1, 1, 0, 0, 0})) +
                     primary::EncodeKeyMessage(2, "PROGRAM_XXX_STARTED", "tongs_move"));
  // Three FC04 responses (transaction ids 1, 2, 3; unit 2; 8 registers; gripper activated).
  std::string mb;
  for (uint8_t tid = 1; tid <= 3; ++tid) {
    mb += std::string("\x00", 1) + static_cast<char>(tid) + std::string("\x00\x00\x00\x13\x02\x04\x10", 7);
    mb += std::string("\x31\x00\x00\x00\x00\x00", 6) + std::string(10, '\0');
  }
  Check("modbus", mb);
}

}  // namespace
}  // namespace tongs::fuzz
