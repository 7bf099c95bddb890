// tongs eval: simulated grasp trials in the paper's protocols (sim/eval.h; docs/eval.md).
//
//   tongs eval --protocol clutter --objects meshes/ --rounds 10        # gpd beside improved
//   tongs eval --protocol clutter --ablation                           # + every improvement alone
//   tongs eval --protocol vgn-pile --objects meshes/ --shard 3/8       # one job of an array
//   tongs eval merge out/shard-* --out out/all                         # the tables of all shards
//   tongs eval replay out/attempts.jsonl --line 7                      # re-run and draw one attempt
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common.h"
#include "engine/config_yaml.h"
#include "geometry/error.h"
#include "sim/eval.h"
#include "sim/render.h"

namespace tongs::cli {
namespace {

namespace fs = std::filesystem;

struct EvalFlags {
  std::string protocol = "clutter";
  std::string eval_config;
  std::string objects;
  std::optional<double> mesh_scale;
  std::optional<int> rounds, trials;
  std::string variants = "gpd,improved";
  bool ablation = false;
  std::string shard = "0/1";
  std::string model;
  std::string precision = "auto";  // the Planner's default (engine/planner.h)
  bool no_pictures = false;
  // merge
  std::vector<std::string> merge_dirs;
  // replay
  std::string record;
  int line = 1;
};

std::vector<std::string> SplitComma(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

ViewCamera ViewOf(const Camera& c) { return ViewThrough(c.intrinsics, c.T_base_camera); }

std::string AttemptTitle(const AttemptRecord& a) {
  std::string who;
  if (a.collided_with >= 0 && a.collided_with < static_cast<int>(a.objects.size()))
    who = " (" + a.objects[static_cast<std::size_t>(a.collided_with)].name + ")";
  else if (a.collided_with == -1)
    who = " (table)";
  return a.variant + " round " + std::to_string(a.round) + " attempt " + std::to_string(a.attempt) + ": " +
         std::string(EnumName(kTrialOutcomeNames, a.outcome)) + who;
}

void DrawAttempt(const std::string& path, const AttemptRecord& a, const Cloud& cloud) {
  DrawOptions opt;
  opt.half_opening_m = 0.5 * (a.gripper.hand.outer_diameter_m - a.gripper.hand.finger_width_m);
  opt.max_grasps = 1;
  opt.title = AttemptTitle(a);
  // Zoom on the objects: the fixed camera sees mostly table.
  Cloud objects;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (cloud.z[i] > 0.005f) objects.PushBack(Vec3f(cloud.x[i], cloud.y[i], cloud.z[i]));
  if (objects.size() == 0) objects = cloud;
  opt.highlight = &objects;
  DrawScene(path, cloud, ZoomToFit(ViewOf(a.camera), objects, 0.7), {a.grasp}, opt);
}

void WriteOutputs(const std::string& dir, const EvalConfig& cfg, const RunRecords& run, const std::string& shard) {
  MakeDirs(dir);
  nlohmann::ordered_json meta;
  meta["format"] = "tongs-eval-run/1";
  meta["variants"] = run.variants;
  meta["shard"] = shard;
  meta["config"] = nlohmann::ordered_json::parse(EvalConfigJson(cfg));
  WriteText(dir + "/run.json", meta.dump(2) + "\n");
  WriteText(dir + "/attempts.jsonl", AttemptsJsonl(run));
  WriteText(dir + "/rounds.jsonl", RoundsJsonl(run));
  WriteText(dir + "/attempts.csv", AttemptsCsv(run));
  const std::string table = MarkdownTable(cfg, run);
  WriteText(dir + "/table.md", "# tongs eval: " + std::string(EnumName(kProtocolNames, cfg.protocol)) + ", seed " +
                                   std::to_string(cfg.seed) + (shard == "0/1" ? "" : ", shard " + shard) + "\n\n" +
                                   table);
  if (run.variants.size() >= 2) {
    std::vector<std::vector<double>> values(2);
    for (const std::string& v : run.variants) {
      const Tally t = TallyOf(run, v);
      values[0].push_back(t.success_rate());
      values[1].push_back(cfg.protocol == Protocol::kClutter || cfg.protocol == Protocol::kIsolated
                              ? t.completion()
                              : (t.objects ? 100.0 * t.successes / t.objects : 0.0));
    }
    const bool vgn = cfg.protocol == Protocol::kVgnPile || cfg.protocol == Protocol::kVgnPacked;
    DrawBarChart(dir + "/ablation.png", run.variants,
                 {vgn ? "grasp success rate (GSR)" : "success rate", vgn ? "declutter rate (DR)" : "completion"},
                 values, "tongs eval " + std::string(EnumName(kProtocolNames, cfg.protocol)) + ": variants on the same scenes");
  }
}

void PrintSummary(const EvalConfig& cfg, const RunRecords& run, const std::string& dir, double seconds) {
  std::printf("%s", MarkdownTable(cfg, run).c_str());
  double plan_ms = 0;
  for (const AttemptRecord& a : run.attempts) plan_ms += a.plan_ms;
  std::printf("\n%zu attempts in %zu rounds, %.1f s; mean planning time %.1f ms. Written: %s/{table.md, "
              "attempts.csv, attempts.jsonl, rounds.jsonl, run.json%s}\n",
              run.attempts.size(), run.rounds.size(), seconds,
              run.attempts.empty() ? 0.0 : plan_ms / static_cast<double>(run.attempts.size()), dir.c_str(),
              run.variants.size() >= 2 ? ", ablation.png" : "");
}

int RunEvalCommand(const CommonFlags& f, const EvalFlags& e) {
  const Protocol* protocol = EnumFromName(kProtocolNames, e.protocol);
  if (!protocol) throw InvalidInput("--protocol must be isolated, clutter, vgn-pile or vgn-packed, got '", e.protocol, "'");
  EvalConfig cfg = EvalConfigFor(*protocol);
  if (!e.eval_config.empty()) config::ReadYaml(ReadText(e.eval_config), cfg, e.eval_config);
  if (!f.config.empty()) cfg.gripper = LoadConfigFile(f.config).candidates.gripper;
  if (e.rounds) cfg.rounds = *e.rounds;
  if (e.trials) cfg.trials_per_object = *e.trials;
  if (f.seed) cfg.seed = *f.seed;
  if (f.samples) cfg.num_samples = *f.samples;
  cfg.Validate("eval.");
  int k = 0, n = 1;
  if (std::sscanf(e.shard.c_str(), "%d/%d", &k, &n) != 2 || n < 1 || k < 0 || k >= n)
    throw InvalidInput("--shard must be K/N with 0 <= K < N, got '", e.shard, "'");
  std::vector<std::string> variants = SplitComma(e.variants);
  if (e.ablation)
    for (const std::string& v : AblationVariants())
      if (std::find(variants.begin(), variants.end(), v) == variants.end()) variants.push_back(v);
  for (const std::string& v : variants) (void)VariantConfig(v);  // bad names fail before any work

  std::vector<MeshAsset> set;
  if (e.objects.empty()) {
    set = ProceduralMeshSet();
  } else {
    MeshSetConfig ms;
    if (e.mesh_scale) ms.scale = *e.mesh_scale;
    set = LoadMeshSet(e.objects, ms);
  }
  const std::string failures_dir = f.out + "/failures";
  MakeDirs(f.out);
  if (!e.no_pictures) MakeDirs(failures_dir);
  const int total_rounds = NumRounds(cfg, set.size());
  std::fprintf(stderr, "tongs eval: protocol %s, %zu objects in the set%s, %d rounds%s, variants %zu, seed %llu\n",
               e.protocol.c_str(), set.size(), e.objects.empty() ? " (procedural)" : "", total_rounds,
               n > 1 ? (" (shard " + e.shard + ")").c_str() : "", variants.size(),
               static_cast<unsigned long long>(cfg.seed));

  EvalRunOptions opt;
  opt.threads = f.threads ? *f.threads : 0;
  opt.shard_index = k;
  opt.shard_count = n;
  opt.model_path = e.model;
  if (const Precision* p = EnumFromName(kPrecisionNames, e.precision)) opt.precision = *p;  // CLI11 checked the name
  if (!e.no_pictures)
    opt.on_attempt = [&](const AttemptRecord& a, const Cloud& cloud, const std::vector<Grasp>&) {
      if (a.success()) return;
      DrawAttempt(failures_dir + "/" + a.variant + "_r" + std::to_string(a.round) + "_a" + std::to_string(a.attempt) +
                      ".png",
                  a, cloud);
    };
  std::size_t mine = 0;
  for (int r = 0; r < total_rounds; ++r) mine += r % n == k;
  Progress bar("eval", std::max<std::size_t>(1, mine * variants.size()));
  opt.on_progress = [&](const EvalProgress& p) { bar.Update(static_cast<std::size_t>(p.rounds_done)); };
  const auto t0 = std::chrono::steady_clock::now();
  const RunRecords run = RunEval(cfg, set, variants, opt);
  bar.Finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  WriteOutputs(f.out, cfg, run, e.shard);
  if (f.json) {
    nlohmann::ordered_json j;
    j["protocol"] = e.protocol;
    j["seconds"] = seconds;
    for (const std::string& v : variants) {
      const Tally t = TallyOf(run, v);
      j["variants"][v] = {{"rounds", t.rounds},       {"attempts", t.attempts},   {"successes", t.successes},
                          {"objects", t.objects},     {"removed", t.removed},     {"success_rate", t.success_rate()},
                          {"completion", t.completion()}, {"collisions", t.collisions}, {"empty", t.empty},
                          {"slipped", t.slipped}};
    }
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  PrintSummary(cfg, run, f.out, seconds);
  return 0;
}

RunRecords ReadRun(const std::string& dir, EvalConfig* cfg) {
  const nlohmann::json meta = [&] {
    try {
      return nlohmann::json::parse(ReadText(dir + "/run.json"));
    } catch (const nlohmann::json::exception&) {
      throw InvalidInput(dir, "/run.json: not valid JSON");
    }
  }();
  if (meta.value("format", "") != "tongs-eval-run/1") throw InvalidInput(dir, "/run.json: not a tongs eval run");
  *cfg = ParseEvalConfigJson(meta.at("config").dump(), dir + "/run.json config");
  RunRecords run;
  run.variants = meta.at("variants").get<std::vector<std::string>>();
  run.attempts = ParseAttemptsJsonl(ReadText(dir + "/attempts.jsonl"), dir + "/attempts.jsonl");
  run.rounds = ParseRoundsJsonl(ReadText(dir + "/rounds.jsonl"), dir + "/rounds.jsonl");
  return run;
}

int RunMerge(const CommonFlags& f, const EvalFlags& e) {
  if (e.merge_dirs.empty()) throw InvalidInput("eval merge: give the shard directories");
  std::vector<RunRecords> shards;
  EvalConfig cfg, first;
  for (std::size_t i = 0; i < e.merge_dirs.size(); ++i) {
    shards.push_back(ReadRun(e.merge_dirs[i], &cfg));
    if (i == 0) first = cfg;
    else if (EvalConfigJson(cfg) != EvalConfigJson(first))
      throw InvalidInput("eval merge: ", e.merge_dirs[i], " ran another config than ", e.merge_dirs[0]);
  }
  const RunRecords run = MergeRuns(shards);
  WriteOutputs(f.out, first, run, "0/1");
  PrintSummary(first, run, f.out, 0.0);
  return 0;
}

int RunReplay(const CommonFlags& f, const EvalFlags& e) {
  const std::string text = ReadText(e.record);
  std::vector<AttemptRecord> records;
  if (e.record.size() > 6 && e.record.substr(e.record.size() - 6) == ".jsonl") {
    records = ParseAttemptsJsonl(text, e.record);
    if (e.line < 1 || e.line > static_cast<int>(records.size()))
      throw InvalidInput("--line must be in [1, ", records.size(), "] for ", e.record, ", got ", e.line);
  } else {
    std::string one = text;
    one.erase(std::remove(one.begin(), one.end(), '\n'), one.end());
    records = ParseAttemptsJsonl(one, e.record);
    if (records.empty()) throw InvalidInput(e.record, ": no attempt record");
  }
  const AttemptRecord& a = records[static_cast<std::size_t>(records.size() == 1 ? 0 : e.line - 1)];
  const Scene scene = SceneOfRecord(a);
  const RenderResult view = Render(scene, a.camera, a.render_seed);
  TrialGrasp g;
  g.T_base_hand = a.grasp.T_base_grasp;
  g.finger_length_m = a.grasp.finger_length_m;
  const TrialResult tr = RunTrial(scene, a.gripper.hand, g, a.trial);
  AttemptRecord replayed = a;
  replayed.outcome = tr.outcome;
  replayed.reason = tr.reason;
  replayed.held = tr.held;
  replayed.collided_with = tr.collided_with;
  MakeDirs(f.out);
  const std::string png = f.out + "/replay_" + a.variant + "_r" + std::to_string(a.round) + "_a" +
                          std::to_string(a.attempt) + ".png";
  DrawAttempt(png, replayed, view.cloud);
  const bool same = tr.outcome == a.outcome && tr.held == a.held;
  std::printf("replay %s round %d attempt %d: recorded %s, replayed %s (%s)%s; %zu points in the view; picture %s\n",
              a.variant.c_str(), a.round, a.attempt, std::string(EnumName(kTrialOutcomeNames, a.outcome)).c_str(),
              std::string(EnumName(kTrialOutcomeNames, tr.outcome)).c_str(), tr.reason.c_str(),
              same ? "" : "  [DIFFERS]", view.cloud.size(), png.c_str());
  return same ? 0 : 1;
}

Command RegisterEval(CLI::App& root, CommonFlags& flags) {
  static EvalFlags e;
  CLI::App* sub = root.add_subcommand("eval", "Simulated grasp trials: isolated, clutter and VGN/GIGA protocols");
  AddCommonFlags(*sub, flags, kConfig | kOut | kSamples | kThreads | kSeed | kJson);
  sub->add_option("--protocol", e.protocol, "isolated | clutter | vgn-pile | vgn-packed")
      ->check(CLI::IsMember({"isolated", "clutter", "vgn-pile", "vgn-packed"}))
      ->capture_default_str();
  sub->add_option("--objects", e.objects, "Mesh directory (.obj/.stl/.ply, optional scales.txt); default: procedural toys");
  sub->add_option("--mesh-scale", e.mesh_scale, "Scale of the mesh files to metres")->check(CLI::PositiveNumber);
  sub->add_option("--rounds", e.rounds, "Rounds (scenes) for clutter and vgn-*")->check(CLI::Range(1, 1000000));
  sub->add_option("--trials", e.trials, "Trials per object (isolated)")->check(CLI::Range(1, 10000));
  sub->add_option("--variants", e.variants,
                  "Comma-separated variants: gpd|improved, then +feature/-feature (preprocess, attention, grid3d, "
                  "projection, conservative, plane-check, selection)")
      ->capture_default_str();
  sub->add_flag("--ablation", e.ablation, "Add gpd with each improvement alone");
  sub->add_option("--shard", e.shard, "K/N: run rounds r with r % N == K")->capture_default_str();
  sub->add_option("--eval-config", e.eval_config, "YAML with EvalConfig fields (sim/eval.h)")->check(CLI::ExistingFile);
  sub->add_option("--model", e.model, "Weight file (.tnn) for every variant; default: the embedded model")
      ->check(CLI::ExistingFile);
  sub->add_option("--precision", e.precision, "Scoring arithmetic of every variant: auto (the planner's default: int8_full with AVX-512 VNNI, else fp32_winograd), fp32 (reference), int8, int8_full, fp32_winograd")
      ->check(CLI::IsMember({"auto", "fp32", "int8", "int8_full", "fp32_winograd"}))
      ->capture_default_str();
  sub->add_flag("--no-pictures", e.no_pictures, "Do not draw a PNG of each failed attempt");

  CLI::App* merge = sub->add_subcommand("merge", "Join shard directories into the tables of the whole run");
  merge->add_option("dirs", e.merge_dirs, "Shard output directories")->required()->check(CLI::ExistingDirectory);
  merge->add_option("--out", flags.out, "Output directory")->capture_default_str();
  CLI::App* replay = sub->add_subcommand("replay", "Re-run one recorded attempt and draw it");
  replay->add_option("record", e.record, "attempts.jsonl (with --line) or a .json holding one record")
      ->required()
      ->check(CLI::ExistingFile);
  replay->add_option("--line", e.line, "Record number in a .jsonl file (1 = first)")->check(CLI::PositiveNumber);
  replay->add_option("--out", flags.out, "Output directory")->capture_default_str();
  sub->require_subcommand(0, 1);
  return {sub, [&flags, merge, replay] {
            if (merge->parsed()) return RunMerge(flags, e);
            if (replay->parsed()) return RunReplay(flags, e);
            return RunEvalCommand(flags, e);
          }};
}

const Register kRegisterEval(RegisterEval);

}  // namespace
}  // namespace tongs::cli
