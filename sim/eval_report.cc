// Records and tables of `tongs eval` (sim/eval.h). The JSON schema is documented in docs/eval.md.
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "geometry/error.h"
#include "sim/eval.h"

namespace tongs {

namespace {

using Json = nlohmann::ordered_json;

// GPD's antipodal label as the records and the CSV spell it.
constexpr EnumEntry<AntipodalLabel> kAnalyticLabelNames[] = {
    {"none", AntipodalLabel::kNone}, {"half", AntipodalLabel::kHalf}, {"full", AntipodalLabel::kFull}};

// VisitFields <-> JSON: the same traversal writes and reads every config struct.
struct JsonOut {
  Json& j;
  template <class T>
  void operator()(const char* name, const T& field) {
    if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      j[name] = field;
    } else {
      Json sub = Json::object();
      JsonOut w{sub};
      const_cast<T&>(field).VisitFields(w);
      j[name] = std::move(sub);
    }
  }
  template <class E, std::size_t N>
  void Enum(const char* name, const E& field, const EnumEntry<E> (&table)[N]) {
    j[name] = std::string(EnumName(table, field));
  }
};

struct JsonIn {
  const Json& j;
  std::string path;
  template <class T>
  void operator()(const char* name, T& field) {
    if (!j.contains(name)) return;  // absent: default (records from older versions)
    const Json& v = j.at(name);
    const std::string where = path + name;
    try {
      if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
        field = v.get<T>();
      } else {
        JsonIn r{v, where + "."};
        field.VisitFields(r);
      }
    } catch (const nlohmann::json::exception&) {
      throw InvalidInput(where, " has the wrong type");
    }
  }
  template <class E, std::size_t N>
  void Enum(const char* name, E& field, const EnumEntry<E> (&table)[N]) {
    if (!j.contains(name)) return;
    const std::string s = j.at(name).is_string() ? j.at(name).get<std::string>() : std::string();
    const E* v = EnumFromName(table, s);
    if (!v) throw InvalidInput(path, name, " has an unknown value '", s, "'");
    field = *v;
  }
};

template <class T>
Json ToJson(const T& cfg) {
  Json j = Json::object();
  JsonOut w{j};
  const_cast<T&>(cfg).VisitFields(w);
  return j;
}

template <class T>
void FromJson(const Json& j, T& cfg, const std::string& path) {
  JsonIn r{j, path};
  cfg.VisitFields(r);
}

Json PoseJson(const Isometry3& T) {
  const Quat q(T.linear());
  const Mat3& R = T.linear();
  // The rotation matrix as well as the quaternion: a quaternion does not read back to the same
  // matrix bit for bit, and replay must rebuild the very same poses.
  return Json{{"position_m", {T.translation().x(), T.translation().y(), T.translation().z()}},
              {"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
              {"rotation_rowmajor", {R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)}}};
}

Isometry3 PoseOf(const Json& j, const std::string& where) {
  try {
    const auto p = j.at("position_m").get<std::vector<double>>();
    const auto q = j.at("quaternion_wxyz").get<std::vector<double>>();
    TONGS_CHECK(p.size() == 3 && q.size() == 4, where, " must have 3 position and 4 quaternion values");
    Isometry3 T = Isometry3::Identity();
    T.linear() = Quat(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
    if (j.contains("rotation_rowmajor")) {
      const auto r = j.at("rotation_rowmajor").get<std::vector<double>>();
      TONGS_CHECK(r.size() == 9, where, ".rotation_rowmajor must have 9 values");
      for (int k = 0; k < 9; ++k) T.linear()(k / 3, k % 3) = r[static_cast<std::size_t>(k)];
    }
    T.translation() = Vec3(p[0], p[1], p[2]);
    return T;
  } catch (const nlohmann::json::exception&) {
    throw InvalidInput(where, " is not a pose {position_m, quaternion_wxyz}");
  }
}

Json AttemptToJson(const AttemptRecord& r) {
  Json j;
  j["format"] = "tongs-eval-attempt/1";
  j["protocol"] = r.protocol;
  j["variant"] = r.variant;
  j["round"] = r.round;
  j["attempt"] = r.attempt;
  j["seed"] = r.seed;
  j["render_seed"] = r.render_seed;
  Json objs = Json::array();
  for (const ObjectState& o : r.objects)
    objs.push_back(Json{{"name", o.name}, {"mesh", o.source}, {"scale", o.scale}, {"T_base_object", PoseJson(o.T_base_object)}});
  j["objects"] = std::move(objs);
  j["table"] = ToJson(r.table);
  j["camera"] = Json{{"intrinsics", ToJson(r.camera.intrinsics)},
                     {"T_base_camera", PoseJson(r.camera.T_base_camera)},
                     {"noise", ToJson(r.camera.noise)}};
  j["gripper"] = ToJson(r.gripper);
  j["trial"] = ToJson(r.trial);
  j["cloud_points"] = r.cloud_points;
  const Grasp& g = r.grasp;
  j["grasp"] = Json{{"T_base_grasp", PoseJson(g.T_base_grasp)},
                    {"width_m", g.width_m},
                    {"approach_depth_m", g.depth_m},
                    {"finger_length_m", g.finger_length_m},
                    {"score_cnn", g.score_cnn},
                    {"score_cluster", g.score_cluster},
                    {"score", g.score},
                    {"flags", g.flags}};
  j["outcome"] = Json{{"result", std::string(EnumName(kTrialOutcomeNames, r.outcome))},
                      {"success", r.success()},
                      {"reason", r.reason},
                      {"held", r.held},
                      {"collided_with", r.collided_with},
                      {"analytic_label", std::string(EnumName(kAnalyticLabelNames, r.analytic))},
                      {"analytic_collides", r.analytic_collides}};
  j["timing"] = Json{{"plan_ms", r.plan_ms}, {"trial_ms", r.trial_ms}};
  return j;
}

AttemptRecord AttemptFromJson(const Json& j, const std::string& where) {
  AttemptRecord r;
  try {
    TONGS_CHECK(j.value("format", std::string()) == "tongs-eval-attempt/1", where,
                ": not a tongs eval attempt record (format tongs-eval-attempt/1)");
    r.protocol = j.at("protocol").get<std::string>();
    r.variant = j.at("variant").get<std::string>();
    r.round = j.at("round").get<int>();
    r.attempt = j.at("attempt").get<int>();
    r.seed = j.at("seed").get<uint64_t>();
    r.render_seed = j.at("render_seed").get<uint64_t>();
    for (const Json& o : j.at("objects"))
      r.objects.push_back({o.at("name").get<std::string>(), o.at("mesh").get<std::string>(), o.at("scale").get<double>(),
                           PoseOf(o.at("T_base_object"), where + ": objects[].T_base_object")});
    FromJson(j.at("table"), r.table, "table.");
    const Json& cam = j.at("camera");
    FromJson(cam.at("intrinsics"), r.camera.intrinsics, "camera.intrinsics.");
    r.camera.T_base_camera = PoseOf(cam.at("T_base_camera"), where + ": camera.T_base_camera");
    FromJson(cam.at("noise"), r.camera.noise, "camera.noise.");
    FromJson(j.at("gripper"), r.gripper, "gripper.");
    FromJson(j.at("trial"), r.trial, "trial.");
    r.cloud_points = j.at("cloud_points").get<std::size_t>();
    const Json& g = j.at("grasp");
    r.grasp.T_base_grasp = PoseOf(g.at("T_base_grasp"), where + ": grasp.T_base_grasp");
    r.grasp.width_m = g.at("width_m").get<double>();
    r.grasp.depth_m = g.at("approach_depth_m").get<double>();
    r.grasp.finger_length_m = g.at("finger_length_m").get<double>();
    r.grasp.score_cnn = g.at("score_cnn").get<float>();
    r.grasp.score_cluster = g.at("score_cluster").get<float>();
    r.grasp.score = g.at("score").get<float>();
    r.grasp.flags = g.at("flags").get<uint8_t>();
    const Json& o = j.at("outcome");
    const std::string result = o.at("result").get<std::string>();
    const TrialOutcome* outcome = EnumFromName(kTrialOutcomeNames, result);
    TONGS_CHECK(outcome, where, ": unknown outcome '", result, "'");
    r.outcome = *outcome;
    r.reason = o.at("reason").get<std::string>();
    r.held = o.at("held").get<std::vector<int>>();
    r.collided_with = o.at("collided_with").get<int>();
    const std::string label = o.at("analytic_label").get<std::string>();
    const AntipodalLabel* analytic = EnumFromName(kAnalyticLabelNames, label);
    TONGS_CHECK(analytic, where, ": unknown analytic_label '", label, "'");
    r.analytic = *analytic;
    r.analytic_collides = o.at("analytic_collides").get<bool>();
    if (j.contains("timing")) {
      r.plan_ms = j["timing"].value("plan_ms", 0.0);
      r.trial_ms = j["timing"].value("trial_ms", 0.0);
    }
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(where, ": malformed attempt record (", e.what(), ")");
  }
  return r;
}

Json RoundToJson(const RoundRecord& r) {
  return Json{{"format", "tongs-eval-round/1"}, {"protocol", r.protocol}, {"variant", r.variant},
              {"round", r.round},  {"object", r.object},   {"objects", r.objects},
              {"attempts", r.attempts}, {"successes", r.successes}, {"removed", r.removed},
              {"fell_out", r.fell_out}, {"end", std::string(EnumName(kRoundEndNames, r.end))}};
}

RoundRecord RoundFromJson(const Json& j, const std::string& where) {
  RoundRecord r;
  try {
    TONGS_CHECK(j.value("format", std::string()) == "tongs-eval-round/1", where, ": not a tongs eval round record");
    r.protocol = j.at("protocol").get<std::string>();
    r.variant = j.at("variant").get<std::string>();
    r.round = j.at("round").get<int>();
    r.object = j.at("object").get<std::string>();
    r.objects = j.at("objects").get<int>();
    r.attempts = j.at("attempts").get<int>();
    r.successes = j.at("successes").get<int>();
    r.removed = j.at("removed").get<int>();
    r.fell_out = j.at("fell_out").get<int>();
    const std::string end = j.at("end").get<std::string>();
    const RoundEnd* e = EnumFromName(kRoundEndNames, end);
    TONGS_CHECK(e, where, ": unknown round end '", end, "'");
    r.end = *e;
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(where, ": malformed round record (", e.what(), ")");
  }
  return r;
}

template <class F>
void ForEachLine(const std::string& text, const std::string& source, F&& f) {
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    Json j;
    try {
      j = Json::parse(line);
    } catch (const nlohmann::json::exception&) {
      throw InvalidInput(source, ":", n, ": not valid JSON");
    }
    f(j, source + ":" + std::to_string(n));
  }
}

std::string Percent(int num, int den) {
  if (den == 0) return "Null";  // the paper's word for no attempts
  char b[32];
  std::snprintf(b, sizeof b, "%.1f%%", 100.0 * num / den);
  return b;
}

std::string Fraction(int num, int den) { return std::to_string(num) + "/" + std::to_string(den); }

}  // namespace

std::string AttemptJson(const AttemptRecord& r) { return AttemptToJson(r).dump(); }

std::string AttemptsJsonl(const RunRecords& run) {
  std::string s;
  for (const AttemptRecord& a : run.attempts) s += AttemptToJson(a).dump() + "\n";
  return s;
}

std::string RoundsJsonl(const RunRecords& run) {
  std::string s;
  for (const RoundRecord& r : run.rounds) s += RoundToJson(r).dump() + "\n";
  return s;
}

std::vector<AttemptRecord> ParseAttemptsJsonl(const std::string& text, const std::string& source) {
  std::vector<AttemptRecord> out;
  ForEachLine(text, source, [&](const Json& j, const std::string& where) { out.push_back(AttemptFromJson(j, where)); });
  return out;
}

std::vector<RoundRecord> ParseRoundsJsonl(const std::string& text, const std::string& source) {
  std::vector<RoundRecord> out;
  ForEachLine(text, source, [&](const Json& j, const std::string& where) { out.push_back(RoundFromJson(j, where)); });
  return out;
}

std::string EvalConfigJson(const EvalConfig& config) { return ToJson(config).dump(2); }

EvalConfig ParseEvalConfigJson(const std::string& text, const std::string& source) {
  Json j;
  try {
    j = Json::parse(text);
  } catch (const nlohmann::json::exception&) {
    throw InvalidInput(source, ": not valid JSON");
  }
  EvalConfig c;
  FromJson(j, c, source + ": ");
  c.Validate(source + ": ");
  return c;
}

std::string AttemptsCsv(const RunRecords& run) {
  std::ostringstream o;
  o.precision(9);
  o << "protocol,variant,round,attempt,objects_in_scene,cloud_points,outcome,success,held,collided_with,"
       "analytic_label,analytic_collides,score,score_cnn,score_cluster,width_m,approach_depth_m,"
       "x_m,y_m,z_m,approach_x,approach_y,approach_z,plan_ms,trial_ms\n";
  for (const AttemptRecord& a : run.attempts) {
    const Vec3 p = a.grasp.T_base_grasp.translation(), ap = a.grasp.T_base_grasp.linear().col(0);
    std::string held;
    for (int h : a.held) {
      if (!held.empty()) held.push_back(' ');
      held.append(std::to_string(h));
    }
    o << a.protocol << ',' << a.variant << ',' << a.round << ',' << a.attempt << ',' << a.objects.size() << ','
      << a.cloud_points << ',' << EnumName(kTrialOutcomeNames, a.outcome) << ',' << (a.success() ? 1 : 0) << ",\""
      << held << "\"," << a.collided_with << ','
      << EnumName(kAnalyticLabelNames, a.analytic) << ','
      << (a.analytic_collides ? 1 : 0) << ',' << a.grasp.score << ',' << a.grasp.score_cnn << ','
      << a.grasp.score_cluster << ',' << a.grasp.width_m << ',' << a.grasp.depth_m << ',' << p.x() << ',' << p.y()
      << ',' << p.z() << ',' << ap.x() << ',' << ap.y() << ',' << ap.z() << ',' << a.plan_ms << ',' << a.trial_ms
      << '\n';
  }
  return o.str();
}

std::string MarkdownTable(const EvalConfig& config, const RunRecords& run) {
  std::ostringstream o;
  std::vector<Tally> tallies;
  for (const std::string& v : run.variants) tallies.push_back(TallyOf(run, v));
  if (config.protocol == Protocol::kIsolated) {
    // HCR'18 Table 1: objects as columns, Success/Attempts and the rate per variant.
    std::vector<std::string> objects;
    for (const RoundRecord& r : run.rounds)
      if (std::find(objects.begin(), objects.end(), r.object) == objects.end()) objects.push_back(r.object);
    o << "| Method | |";
    for (const std::string& name : objects) o << ' ' << name << " |";
    o << " Total |\n|---|---|";
    for (std::size_t i = 0; i <= objects.size(); ++i) o << "---|";
    o << '\n';
    for (const std::string& v : run.variants) {
      std::vector<int> succ(objects.size(), 0), att(objects.size(), 0);
      for (const RoundRecord& r : run.rounds) {
        if (r.variant != v) continue;
        const std::size_t k = std::find(objects.begin(), objects.end(), r.object) - objects.begin();
        succ[k] += r.successes;
        att[k] += r.attempts;
      }
      int ts = 0, ta = 0;
      o << "| " << v << " | Success/Attempts |";
      for (std::size_t k = 0; k < objects.size(); ++k) {
        o << ' ' << Fraction(succ[k], att[k]) << " |";
        ts += succ[k];
        ta += att[k];
      }
      o << ' ' << Fraction(ts, ta) << " |\n| | Success rate of grasp attempts |";
      for (std::size_t k = 0; k < objects.size(); ++k) o << ' ' << Percent(succ[k], att[k]) << " |";
      o << ' ' << Percent(ts, ta) << " |\n";
    }
    o << "\nTrials per object: " << config.trials_per_object << "; a trial without any grasp is not an attempt "
      << "(the paper's \"0/0\", Null).\n";
    return o.str();
  }
  const bool vgn = config.protocol != Protocol::kClutter;
  if (!vgn) {
    // HCR'18 Table 2.
    o << "| Method | Success/Attempts | Num grasped/total objects | Success rate of attempted grasps | Completion rate |"
         " Collisions | Empty | Slipped | GPD label FULL: physical success |\n"
         "|---|---|---|---|---|---|---|---|---|\n";
    for (const Tally& t : tallies)
      o << "| " << t.variant << " | " << Fraction(t.successes, t.attempts) << " | " << Fraction(t.removed, t.objects)
        << " | " << Percent(t.successes, t.attempts) << " | " << Percent(t.removed, t.objects) << " | " << t.collisions
        << " | " << t.empty << " | " << t.slipped << " | " << Fraction(t.analytic_full_success, t.analytic_full) << " |\n";
    o << "| *paper: GPD (real UR5)* | 32/45 | 44/80 | 71.1% | 55% | | | | |\n"
         "| *paper: improved GPD (real UR5)* | 51/56 | 63/80 | 91.1% | 78.8% | | | | |\n";
    o << "\nRounds: " << (tallies.empty() ? 0 : tallies.front().rounds) << " of " << config.scene.n_objects
      << " objects; a round ends when the table is clear, the planner finds no grasp, or after "
      << config.max_consecutive_failures << " failures in a row.\n";
    return o.str();
  }
  // VGN/GIGA: GSR and DR (DR = successes / objects, as GIGA's code computes it).
  o << "| Method | GSR (%) | DR (%) | Success/Attempts | Successes/objects | Rounds |\n|---|---|---|---|---|---|\n";
  for (const Tally& t : tallies)
    o << "| " << t.variant << " | " << Percent(t.successes, t.attempts) << " | " << Percent(t.successes, t.objects)
      << " | " << Fraction(t.successes, t.attempts) << " | " << Fraction(t.successes, t.objects) << " | " << t.rounds
      << " |\n";
  if (config.protocol == Protocol::kVgnPile)
    o << "| *GIGA paper: GPD, pile* | 17.7 ± 2.3 | 9.2 ± 1.3 | | | 100 x 5 seeds |\n"
         "| *GIGA paper: GIGA, pile* | 69.3 ± 3.3 | 49.8 ± 3.9 | | | 100 x 5 seeds |\n";
  else
    o << "| *GIGA paper: GPD, packed* | 35.4 ± 1.9 | 30.7 ± 2.0 | | | 100 x 5 seeds |\n"
         "| *GIGA paper: GIGA, packed* | 83.5 ± 2.4 | 84.3 ± 2.2 | | | 100 x 5 seeds |\n";
  o << "\nSimulator: MuJoCo (GIGA: PyBullet); objects: the given set (GIGA: its 40 test objects).\n";
  return o.str();
}

}  // namespace tongs
