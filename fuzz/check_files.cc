// Config (YAML), model weights and grasps.json: the files a user hands the CLI besides clouds.
#include <sstream>
#include <string>
#include <vector>

#include "engine/planner.h"
#include "fuzz/check_common.h"
#include "nn/lenet.h"
#include "robot/grasps_json.h"

namespace tongs::fuzz {

bool FuzzConfigYaml(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return detail::GuardReader("config_yaml", [&] {
    PlannerConfig cfg;
    try {
      cfg = ParseConfig(text, "fuzz.yaml");
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kInvalidInput)  // a bad config is bad input, exit code 2
        Finding("config_yaml", std::string("config error with code ") + std::to_string(static_cast<int>(e.code())) +
                                   ": " + e.what());
      return false;
    }
    // An accepted config is valid and survives `tongs config --dump` unchanged:
    // ParseConfig(DumpConfig(c)) == c, checked as dump(parse(dump(c))) == dump(c).
    try {
      cfg.Validate();
    } catch (const Error& e) {
      Finding("config_yaml", std::string("ParseConfig returned a config that fails Validate: ") + e.what());
    }
    const std::string dump = DumpConfig(cfg);
    PlannerConfig again;
    try {
      again = ParseConfig(dump, "dump");
    } catch (const Error& e) {
      Finding("config_yaml", std::string("DumpConfig output does not parse: ") + e.what() + "\n" + dump);
    }
    const std::string dump2 = DumpConfig(again);
    if (dump2 != dump) Finding("config_yaml", "dump round trip differs:\n" + dump + "\n---\n" + dump2);
    return true;
  });
}

bool FuzzWeights(const uint8_t* data, size_t size) {
  const std::string path = detail::ScratchFile("in.tnn", data, size);
  return detail::GuardReader("weights", [&] {
    const LeNetWeights w = LoadWeightFile(path);
    try {
      w.Validate();
    } catch (const Error& e) {
      Finding("weights", std::string("accepted weights fail Validate: ") + e.what());
    }
    // The format is canonical: a file that parses is exactly what SerializeWeights writes.
    const std::vector<uint8_t> back = SerializeWeights(w);
    if (back.size() != size || !std::equal(back.begin(), back.end(), data))
      Finding("weights", "SerializeWeights(ParseWeights(bytes)) != bytes");
  });
}

bool FuzzGraspJson(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  static const robot::PickConfig config;
  bool accepted = false;
  for (const bool camera : {false, true}) {
    accepted = detail::GuardReader("grasp_json", [&] {
      std::vector<robot::GraspToExecute> grasps;
      try {
        grasps = robot::ParseGraspsJson(text, "fuzz.json", camera, config);
      } catch (const Error& e) {
        if (e.code() != ErrorCode::kInvalidInput)
          Finding("grasp_json", std::string("error with code ") + std::to_string(static_cast<int>(e.code())) + ": " +
                                    e.what());
        return false;
      }
      if (grasps.empty()) Finding("grasp_json", "parser returned no grasps without an error");
      // The executor's contract: finite rigid transforms (PickExecutor::Execute re-checks finiteness).
      for (const auto& g : grasps) {
        if (!g.T_base_grasp.matrix().allFinite()) Finding("grasp_json", "non-finite grasp pose accepted");
        const Mat3 R = g.T_base_grasp.linear();
        if (!(R.transpose() * R).isIdentity(1e-5)) Finding("grasp_json", "non-rigid grasp pose accepted");
      }
      return true;
    });
  }
  return accepted;
}

}  // namespace tongs::fuzz
