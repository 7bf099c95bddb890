// tongs detect: one plan() on a file or the embedded demo scene; prints the top grasps, writes
// <out>/grasps.json, <out>/grasps.png and <out>/cloud.ply (the preprocessed cloud).
#include <cstdio>
#include <nlohmann/json.hpp>

#include "common.h"
#include "geometry/io/cloud_io.h"

namespace tongs::cli {
namespace {

struct DetectFlags {
  DepthFlags depth;
  std::string trace;
  int top = 5;
};

int RunDetect(const CommonFlags& f, const DetectFlags& d) {
  const PlannerConfig cfg = ConfigFromFlags(f);
  const Input in = LoadInput(f, d.depth);
  Planner planner(cfg);
  const Deadline deadline = f.deadline_ms ? Deadline::In(*f.deadline_ms) : Deadline::Never();
  const Result& r = planner.plan(ObservationOf(in), deadline);

  MakeDirs(f.out);
  WriteGraspsJson(f.out + "/grasps.json", in, cfg, r);
  WriteCloud(planner.processed_cloud(), f.out + "/cloud.ply");
  const ViewCamera cam = ZoomToFit(in.camera ? *in.camera : FitCamera(in.cloud),
                                   planner.processed_cloud().empty() ? in.cloud : planner.processed_cloud());
  DrawOptions opt;
  opt.highlight = &planner.processed_cloud();
  opt.half_opening_m = 0.5 * (cfg.candidates.gripper.hand.outer_diameter_m - cfg.candidates.gripper.hand.finger_width_m);
  opt.title = "tongs " + std::string(EnumName(kModeNames, cfg.mode)) + " | " + in.name;
  DrawScene(f.out + "/grasps.png", in.cloud, cam, r.grasps, opt);
  if (!d.trace.empty()) WriteChromeTrace(d.trace, r.times, std::string(EnumName(kModeNames, cfg.mode)));

  if (f.json) {
    nlohmann::json j;
    j["input"] = in.name;
    j["mode"] = std::string(EnumName(kModeNames, cfg.mode));
    j["precision"] = std::string(EnumName(kPrecisionNames, planner.precision()));
    j["grasps"] = r.grasps.size();
    j["partial"] = r.partial;
    j["best_score"] = r.grasps.empty() ? 0.0f : r.grasps[0].score;
    for (std::size_t s = 0; s < StageTimes::kStages; ++s) j["times_ms"][kStageNames[s]] = r.times.ms[s];
    j["times_ms"]["total"] = r.times.total_ms;
    j["out"] = f.out;
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("tongs detect: %s, mode %s (%s scoring), %zu points -> %zu after preprocessing%s\n", in.name.c_str(),
              EnumName(kModeNames, cfg.mode).data(), EnumName(kPrecisionNames, planner.precision()).data(), r.stats.points_in, r.stats.points_kept,
              r.stats.plane_removed ? " (support plane removed)" : r.stats.plane_found ? " (support plane found)" : "");
  std::printf("  %zu samples, %zu candidates (%zu projected), %zu scored (+%zu in selection), %.1f ms%s\n",
              r.stats.samples, r.stats.candidates, r.stats.projected, r.stats.scored, r.stats.extra_scored,
              r.times.total_ms, r.partial ? ", PARTIAL (deadline)" : "");
  if (r.grasps.empty()) std::printf("  no grasp found\n");
  const int n = std::min<int>(d.top, static_cast<int>(r.grasps.size()));
  if (n > 0) std::printf("  rank   score   S_cnn     S_k  width_mm  position_m (palm)          approach\n");
  for (int k = 0; k < n; ++k) {
    const Grasp& g = r.grasps[k];
    const Vec3 p = g.T_base_grasp.translation(), a = g.T_base_grasp.linear().col(0);
    std::printf("  %4d %7.2f %7.2f %7.2f %9.1f  (%6.3f, %6.3f, %6.3f)  (%5.2f, %5.2f, %5.2f)\n", k + 1, g.score,
                g.score_cnn, g.score_cluster, g.width_m * 1e3, p.x(), p.y(), p.z(), a.x(), a.y(), a.z());
  }
  std::printf("  wrote %s/grasps.json, %s/grasps.png, %s/cloud.ply\n", f.out.c_str(), f.out.c_str(), f.out.c_str());
  return 0;
}

Command RegisterDetect(CLI::App& root, CommonFlags& f) {
  static DetectFlags d;
  CLI::App* sub = root.add_subcommand("detect", "Detect grasps on a cloud file or the embedded demo scene");
  AddCommonFlags(*sub, f, kAll);
  AddDepthFlags(*sub, d.depth);
  sub->add_option("--trace", d.trace, "Write a Chrome/Perfetto trace of the plan() call to FILE");
  sub->add_option("--top", d.top, "Grasps printed")->capture_default_str()->check(CLI::Range(0, 1000));
  return {sub, [&f] { return RunDetect(f, d); }};
}

const Register kRegister(RegisterDetect);

}  // namespace
}  // namespace tongs::cli
