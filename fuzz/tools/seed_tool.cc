// fuzz_seed_tool OUT_DIR: writes the seeds that the product's own encoders produce (configs from
// DumpConfig, controller byte streams from robot/ur/ur_protocol.h, Modbus responses from
// robot/robotiq/robotiq_protocol.h, a weight-file prefix from SerializeWeights) into
// OUT_DIR/<target>/. fuzz/make_corpus.py adds the files of ../shared/data and the golden bytes
// of robot-protocols.md. Nothing here is committed output: scripts/fuzz regenerates it.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "engine/planner.h"
#include "nn/lenet.h"
#include "robot/robotiq/robotiq_protocol.h"
#include "robot/ur/ur_protocol.h"
#include "sim/eval.h"

namespace {

namespace fs = std::filesystem;
namespace rtde = tongs::robot::ur::rtde;
namespace primary = tongs::robot::ur::primary;
namespace robotiq = tongs::robot::robotiq;

fs::path g_out;
int g_files = 0;

void Put(const std::string& target, const std::string& name, const std::string& bytes) {
  fs::create_directories(g_out / target);
  std::ofstream f(g_out / target / name, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ++g_files;
}

std::string U32(uint32_t v) {
  return {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8), static_cast<char>(v)};
}

void Configs() {
  Put("config_yaml", "dump_improved.yaml", tongs::DumpConfig(tongs::PlannerConfig::ForMode(tongs::Mode::kImproved)));
  Put("config_yaml", "dump_gpd.yaml", tongs::DumpConfig(tongs::PlannerConfig::ForMode(tongs::Mode::kGpd)));
  Put("config_yaml", "mode_only.yaml", "mode: gpd\n");
  Put("config_yaml", "flow.yaml", "{mode: improved, seed: 3, threads: 1, preprocess: {}}\n");
  Put("config_yaml", "empty.yaml", "");
}

void Weights() {
  tongs::LeNetWeights w;
  w.conv1_w.assign(20 * 15 * 5 * 5, 0.01f);
  w.conv1_b.assign(20, 0.0f);
  w.conv2_w.assign(50 * 20 * 5 * 5, 0.01f);
  w.conv2_b.assign(50, 0.0f);
  w.ip1_w.assign(500 * 7200, 0.001f);
  w.ip1_b.assign(500, 0.0f);
  w.ip2_w.assign(2 * 500, 0.01f);
  w.ip2_b.assign(2, 0.0f);
  const std::vector<uint8_t> bytes = tongs::SerializeWeights(w);
  // Every valid file is ~14 MB (LeNet-15's shapes are fixed): seed the header, the tensor table
  // and the start of the data, where all the parsing decisions are made.
  for (size_t n : {16, 64, 512, 2048}) {
    const size_t k = std::min(n, bytes.size());
    Put("weights", "prefix_" + std::to_string(k) + ".tnn", std::string(bytes.begin(), bytes.begin() + static_cast<long>(k)));
  }
}

void Grasps() {
  Put("grasp_json", "matrix.json",
      R"({"schema": "tongs.grasps/1", "grasps": [{"T_base_grasp": [[1,0,0,0.4],[0,1,0,0],[0,0,1,0.1],[0,0,0,1]], "width_m": 0.03, "score": 0.9}]})");
  Put("grasp_json", "axes.json",
      R"([{"position_m": [0.4, 0.0, 0.1], "approach": [0,0,-1], "binormal": [0,1,0], "axis": [1,0,0], "width_m": 0.05}])");
  Put("grasp_json", "two.json",
      R"({"grasps": [{"position_m": [0.1,0.2,0.3], "approach": [1,0,0], "binormal": [0,1,0], "axis": [0,0,1]}, {"T_base_grasp": [[0,-1,0,0],[1,0,0,0],[0,0,1,0],[0,0,0,1]]}]})");
}

// An attempt and a round record as `tongs eval` writes them, and a run config.
void EvalRecords() {
  tongs::AttemptRecord a;
  a.protocol = "clutter";
  a.variant = "improved";
  a.objects = {{"box_0", "procedural:box:0.0500,0.0300,0.0400", 1.0, tongs::Isometry3::Identity()}};
  a.camera = tongs::MakeCamera(tongs::EvalConfigFor(tongs::Protocol::kClutter).camera);
  a.outcome = tongs::TrialOutcome::kSuccess;
  a.held = {0};
  a.reason = "holding object 0 (box_0)";
  tongs::RunRecords run;
  run.attempts = {a, a};
  run.attempts[1].attempt = 1;
  tongs::RoundRecord r;
  r.protocol = "clutter";
  r.variant = "improved";
  r.objects = 1;
  r.attempts = r.successes = r.removed = 1;
  run.rounds = {r};
  Put("eval_record", "attempts.jsonl", tongs::AttemptsJsonl(run));
  Put("eval_record", "rounds.jsonl", tongs::RoundsJsonl(run));
  Put("eval_record", "config_clutter.json", tongs::EvalConfigJson(tongs::EvalConfigFor(tongs::Protocol::kClutter)));
  Put("eval_record", "config_vgn.json", tongs::EvalConfigJson(tongs::EvalConfigFor(tongs::Protocol::kVgnPile)));
}

std::string RtdeHandshake(int protocol, int major, const std::string& out_types, const std::string& in_types) {
  std::string s;
  if (protocol == 1) s += rtde::Encode(rtde::Type::kRequestProtocolVersion, std::string(1, '\0'));  // v2 refused
  s += rtde::Encode(rtde::Type::kRequestProtocolVersion, std::string(1, '\x01'));
  s += rtde::Encode(rtde::Type::kGetUrcontrolVersion, U32(static_cast<uint32_t>(major)) + U32(9) + U32(4) + U32(0));
  s += rtde::Encode(rtde::Type::kSetupOutputs, (protocol >= 2 ? std::string(1, '\x01') : std::string()) + out_types);
  s += rtde::Encode(rtde::Type::kSetupInputs, std::string(1, '\x02') + in_types);
  s += rtde::Encode(rtde::Type::kStart, std::string(1, '\x01'));
  return s;
}

void Rtde() {
  const std::string types = "DOUBLE,VECTOR6D,VECTOR6D,INT32,INT32,UINT32,INT32,INT32";
  std::string values(8 + 48 + 48 + 5 * 4, '\0');
  values[8 + 48 + 48 + 3] = 7;  // robot_mode RUNNING
  values[8 + 48 + 48 + 7] = 1;  // safety_mode NORMAL
  const std::string v2 = RtdeHandshake(2, 5, types, "INT32");
  Put("rtde", "session_v2.bin", v2 + rtde::EncodeData(1, values) + rtde::EncodeData(1, values));
  Put("rtde", "session_cb3.bin", RtdeHandshake(2, 3, types, "INT32") + rtde::EncodeData(1, values));
  // v1: no recipe id in the setup reply or the data packages.
  Put("rtde", "session_v1.bin", RtdeHandshake(1, 5, types, "INT32") + rtde::Encode(rtde::Type::kDataPackage, values));
  Put("rtde", "not_found.bin", RtdeHandshake(2, 5, "DOUBLE,NOT_FOUND,VECTOR6D,INT32,INT32,UINT32,INT32,INT32", "INT32"));
  Put("rtde", "in_use.bin", RtdeHandshake(2, 5, types, "IN_USE"));
  const std::string text = rtde::Encode(rtde::Type::kTextMessage, std::string("\x05hello\x04test\x02", 12));
  Put("rtde", "text_between.bin", text + v2 + text + rtde::EncodeData(1, values));
  Put("rtde", "short_data.bin", v2 + rtde::EncodeData(1, values.substr(0, 20)));
}

void Dashboard() {
  const std::string banner = "Connected: Universal Robots Dashboard Server\n";
  Put("dashboard", "session.txt",
      banner + "Robotmode: RUNNING\nSafetymode: NORMAL\nStarting program\nStopped\nURSoftware 5.9.4.0 (Jan 01 2021)\n");
  Put("dashboard", "protective.txt", banner + "Robotmode: IDLE\nSafetymode: PROTECTIVE_STOP\nFailed to execute: play\n");
  Put("dashboard", "crlf.txt", "Connected: Universal Robots Dashboard Server\r\nRobotmode: POWER_OFF \r\n");
  Put("dashboard", "banner_only.txt", banner);
}

void Primary() {
  primary::RobotModeData m;
  m.power_on = true;
  m.robot_mode = 7;
  m.timestamp = 123456;
  const tongs::robot::Joints q{0, -1.57, 1.57, 0, 0, 0};
  const std::string version = primary::EncodeVersionMessage(1, "URControl", 5, 9, 4, 1234);
  Put("primary", "version_state.bin",
      version + primary::EncodeRobotState(primary::EncodeRobotModeData(m) + primary::EncodeJointData(q, q) +
                                          primary::EncodeCartesianInfo({0.1, 0.2, 0.3, 0, 3.14, 0})));
  for (size_t len : {38, 46, 47})
    Put("primary", "mode_" + std::to_string(len) + ".bin", primary::EncodeRobotState(primary::EncodeRobotModeData(m, len)));
  // Unknown sub-package type 99 and an over-long CARTESIAN_INFO (101 bytes: + TCP offset).
  std::string unknown = U32(9) + std::string(1, '\x63') + "abcd";
  std::string cart = primary::EncodeCartesianInfo({0, 0, 0, 0, 0, 0});
  std::string longer = U32(101) + cart.substr(4, 1) + cart.substr(5) + std::string(101 - cart.size(), '\0');
  Put("primary", "skip.bin", primary::EncodeRobotState(unknown + longer));
  Put("primary", "key.bin", primary::EncodeKeyMessage(5, "PROGRAM_XXX_STARTED", "tongs_move_1") +
                                primary::EncodeKeyMessage(6, "PROGRAM_XXX_STOPPED", "tongs_move_1"));
  // Unknown package type (MODBUS_INFO 5) skipped by length.
  Put("primary", "unknown_package.bin", U32(9) + std::string(1, '\x05') + "wxyz" + version);
}

std::string Fc04Response(uint16_t tid, const robotiq::Bytes16& bytes) {
  const robotiq::Registers8 regs = robotiq::PackRegisters(bytes);
  std::string pdu = {'\x04', '\x10'};
  for (uint16_t r : regs) {
    pdu.push_back(static_cast<char>(r >> 8));
    pdu.push_back(static_cast<char>(r));
  }
  const uint16_t len = static_cast<uint16_t>(pdu.size() + 1);
  std::string adu = {static_cast<char>(tid >> 8), static_cast<char>(tid), 0, 0, static_cast<char>(len >> 8),
                     static_cast<char>(len), '\x02'};
  return adu + pdu;
}

void Modbus() {
  using robotiq::Model;
  robotiq::Status s;
  s.act = true;
  s.imc = 3;
  s.gto = true;
  s.sta = 3;
  s.detect = {3, 3, 3, 0};
  s.position_echo = 140;
  s.position = 140;
  std::string ok;
  for (uint16_t tid = 1; tid <= 3; ++tid) ok += Fc04Response(tid, robotiq::EncodeStatus(Model::k3Finger, s));
  Put("modbus", "status_x3.bin", ok);
  robotiq::Status f = s;
  f.fault = 0x0E;
  Put("modbus", "fault.bin", Fc04Response(1, robotiq::EncodeStatus(Model::k3Finger, f)));
  // Modbus exception reply (function 0x84, code 2: illegal data address).
  Put("modbus", "exception.bin", std::string("\x00\x01\x00\x00\x00\x03\x02\x84\x02", 9));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_seed_tool OUT_DIR\n");
    return 2;
  }
  g_out = argv[1];
  Configs();
  Weights();
  Grasps();
  EvalRecords();
  Rtde();
  Dashboard();
  Primary();
  Modbus();
  std::printf("seed_tool: %d seeds in %s\n", g_files, g_out.c_str());
  return 0;
}
