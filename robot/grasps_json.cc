#include "robot/grasps_json.h"

#include <nlohmann/json.hpp>

#include <sstream>

#include "geometry/error.h"

namespace tongs::robot {
namespace {

using Json = nlohmann::json;

// Every access checks the JSON type first: nlohmann's const operator[] does not bounds-check
// arrays (a short row of T_base_grasp read past the end), and get<double>() / value() throw
// json::type_error, which is not a tongs::Error (both found by fuzz/, target grasp_json).
double Number(const Json& v, const std::string& path, const std::string& what) {
  if (!v.is_number()) throw InvalidInput(path, ": ", what, " must be a number");
  return v.get<double>();
}

double OptionalNumber(const Json& g, const char* key, const std::string& path) {
  const auto it = g.find(key);
  return it == g.end() ? 0.0 : Number(*it, path, std::string("'") + key + "'");
}

Vec3 ReadVec3(const Json& g, const char* key, const std::string& path) {
  const auto it = g.find(key);
  if (it == g.end() || !it->is_array() || it->size() != 3)
    throw InvalidInput(path, ": grasp field '", key, "' must be [x, y, z]");
  return Vec3(Number((*it)[0], path, key), Number((*it)[1], path, key), Number((*it)[2], path, key));
}

}  // namespace

std::vector<GraspToExecute> ParseGraspsJson(const std::string& text, const std::string& path, bool camera_frame,
                                            const PickConfig& cfg) {
  Json j;
  try {
    std::istringstream in(text);  // stream form, as the CLI read files: trailing text is ignored
    in >> j;
  } catch (const std::exception& e) {
    throw InvalidInput(path, ": not JSON: ", e.what());
  }
  const Json* list = &j;
  if (j.is_object()) {
    const auto it = j.find("grasps");
    if (it == j.end()) throw InvalidInput(path, ": no grasps");
    list = &*it;
  }
  if (!list->is_array()) throw InvalidInput(path, ": grasps must be a JSON array");
  std::vector<GraspToExecute> out;
  for (const auto& g : *list) {
    if (!g.is_object()) throw InvalidInput(path, ": grasp ", out.size() + 1, " must be a JSON object");
    Isometry3 T = Isometry3::Identity();
    if (const auto m = g.find("T_base_grasp"); m != g.end()) {
      if (!m->is_array() || m->size() != 4) throw InvalidInput(path, ": T_base_grasp must be 4x4");
      for (int r = 0; r < 4; ++r) {
        const Json& row = (*m)[static_cast<std::size_t>(r)];
        if (!row.is_array() || row.size() != 4) throw InvalidInput(path, ": T_base_grasp must be 4x4");
        for (int c = 0; c < 4; ++c) T.matrix()(r, c) = Number(row[static_cast<std::size_t>(c)], path, "T_base_grasp");
      }
    } else {
      T.linear().col(0) = ReadVec3(g, "approach", path);
      T.linear().col(1) = ReadVec3(g, "binormal", path);
      T.linear().col(2) = ReadVec3(g, "axis", path);
      T.translation() = ReadVec3(g, "position_m", path);
    }
    if (!T.matrix().allFinite() || !(T.linear().transpose() * T.linear()).isIdentity(1e-6))
      throw InvalidInput(path, ": grasp ", out.size() + 1, " is not a rigid transform");
    const double width = OptionalNumber(g, "width_m", path);
    GraspToExecute e = camera_frame ? GraspFromCamera(T, width, 0.0, cfg) : GraspToExecute{T, width, 0.0, 0.0};
    e.score = OptionalNumber(g, "score", path);
    out.push_back(e);
  }
  if (out.empty()) throw InvalidInput(path, ": no grasps");
  return out;
}

}  // namespace tongs::robot
