// tongs bench: N plan() calls on one input; p50/p90/p99/max per stage and end to end.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <vector>

#include "common.h"

namespace tongs::cli {
namespace {

struct BenchFlags {
  DepthFlags depth;
  int runs = 50;
  int warmup = 2;
  bool sweep_deadline = false;
};

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  // Nearest-rank percentile: the smallest value with at least p% of samples at or below it.
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

// Best grasp score against the deadline (issue 5): for each deadline, `runs` plans; the median of
// the best S (no grasp: not plotted) and the share of partial results. Writes <out>/deadline.png.
int RunDeadlineSweep(const CommonFlags& f, const BenchFlags& b, const PlannerConfig& cfg, const Input& in) {
  Planner planner(cfg);
  const Observation obs = ObservationOf(in);
  for (int i = 0; i < b.warmup; ++i) planner.plan(obs);
  const std::vector<double> deadlines = {5, 10, 20, 30, 50, 75, 100, 150, 200, 300, 500, 1000};
  std::vector<double> best(deadlines.size(), std::nan("")), partial(deadlines.size(), 0), latency(deadlines.size(), 0),
      latency_max(deadlines.size(), 0);
  Progress progress("deadline sweep", deadlines.size() * static_cast<std::size_t>(b.runs));
  std::size_t done = 0;
  for (std::size_t d = 0; d < deadlines.size(); ++d) {
    std::vector<double> s, t;
    for (int i = 0; i < b.runs; ++i) {
      const Result& r = planner.plan(obs, Deadline::In(deadlines[d]));
      if (!r.grasps.empty()) s.push_back(r.grasps[0].score);
      t.push_back(r.times.total_ms);
      partial[d] += r.partial ? 1.0 / b.runs : 0.0;
      progress.Update(++done);
    }
    if (!s.empty()) best[d] = Percentile(s, 50);
    latency[d] = Percentile(t, 50);
    latency_max[d] = *std::max_element(t.begin(), t.end());
  }
  progress.Finish();
  MakeDirs(f.out);
  const std::string png = f.out + "/deadline.png";
  DrawDeadlinePlot(png, deadlines, best, partial, latency,
                   in.name + ", " + std::string(EnumName(kModeNames, cfg.mode)) + ", " +
                       std::to_string(cfg.candidates.sampler.num_samples) + " samples");
  std::printf("  deadline_ms  best_S(p50)  partial  latency_ms(p50)  latency_ms(max)\n");
  for (std::size_t d = 0; d < deadlines.size(); ++d)
    std::printf("  %11.0f  %11.2f  %6.0f%%  %15.1f  %15.1f\n", deadlines[d], best[d], 100 * partial[d], latency[d],
                latency_max[d]);
  std::printf("  wrote %s\n", png.c_str());
  return 0;
}


int RunBench(const CommonFlags& f, const BenchFlags& b) {
  const PlannerConfig cfg = ConfigFromFlags(f);
  const Input in = LoadInput(f, b.depth);
  if (b.sweep_deadline) return RunDeadlineSweep(f, b, cfg, in);
  Planner planner(cfg);
  const Observation obs = ObservationOf(in);
  for (int i = 0; i < b.warmup; ++i) planner.plan(obs);

  constexpr std::size_t kS = StageTimes::kStages;
  std::vector<std::vector<double>> stage(kS);
  constexpr std::size_t kSteps = kPreprocessStepNames.size();
  std::vector<std::vector<double>> step(kSteps);  // preprocessing's steps, inside its stage
  std::vector<bool> step_ran(kSteps, false);
  std::vector<double> total, overrun;  // overrun: how long after the deadline plan() returned (0: in time)
  std::size_t partial = 0, empty = 0, late = 0;
  Progress progress("bench", static_cast<std::size_t>(b.runs));
  for (int i = 0; i < b.runs; ++i) {
    const Deadline deadline = f.deadline_ms ? Deadline::In(*f.deadline_ms) : Deadline::Never();
    const Result& r = planner.plan(obs, deadline);
    for (std::size_t s = 0; s < kS; ++s) stage[s].push_back(r.times.ms[s]);
    double step_ms[kSteps] = {};
    for (std::size_t k = 0; k < r.times.num_spans; ++k) {
      const StageTimes::Span& sp = r.times.spans[k];
      if (sp.step == 0) continue;
      step_ms[sp.step - 1u] += static_cast<double>(sp.dur_ns) * 1e-6;
      step_ran[sp.step - 1u] = true;
    }
    for (std::size_t k = 0; k < kSteps; ++k) step[k].push_back(step_ms[k]);
    total.push_back(r.times.total_ms);
    if (f.deadline_ms) {
      const double past = std::chrono::duration<double, std::milli>(Clock::now() - deadline.at()).count();
      overrun.push_back(std::max(0.0, past));
      late += past > 0;
    }
    partial += r.partial;
    empty += r.grasps.empty();
    progress.Update(static_cast<std::size_t>(i + 1));
  }
  progress.Finish();

  const char* mode = EnumName(kModeNames, cfg.mode).data();
  const int threads = planner.threads();
  if (f.json) {
    nlohmann::json j;
    j["input"] = in.name;
    j["mode"] = mode;
    j["precision"] = std::string(EnumName(kPrecisionNames, planner.precision()));
    j["threads"] = threads;
    j["samples"] = cfg.candidates.sampler.num_samples;
    j["runs"] = b.runs;
    j["partial_runs"] = partial;
    j["empty_runs"] = empty;
    auto row = [](const std::vector<double>& v) {
      return nlohmann::json{{"p50", Percentile(v, 50)}, {"p90", Percentile(v, 90)}, {"p99", Percentile(v, 99)},
                            {"max", *std::max_element(v.begin(), v.end())}};
    };
    for (std::size_t s = 0; s < kS; ++s) j["stages_ms"][kStageNames[s]] = row(stage[s]);
    for (std::size_t k = 0; k < kSteps; ++k)
      if (step_ran[k]) j["preprocess_steps_ms"][kPreprocessStepNames[k]] = row(step[k]);
    j["total_ms"] = row(total);
    if (f.deadline_ms) {
      j["deadline_ms"] = *f.deadline_ms;
      j["late_runs"] = late;
      j["overrun_ms"] = row(overrun);
    }
    std::printf("%s\n", j.dump().c_str());
    return 0;
  }
  std::printf("tongs bench: %s, mode %s (%s scoring), %d samples, threads %d, %d runs (+%d warm-up)\n",
              in.name.c_str(), mode, EnumName(kPrecisionNames, planner.precision()).data(),
              cfg.candidates.sampler.num_samples, threads, b.runs, b.warmup);
  std::printf("  %-16s %9s %9s %9s %9s\n", "stage [ms]", "p50", "p90", "p99", "max");
  auto print_row = [](const std::string& name, const std::vector<double>& v) {
    std::printf("  %-16s %9.3f %9.3f %9.3f %9.3f\n", name.c_str(), Percentile(v, 50), Percentile(v, 90),
                Percentile(v, 99), *std::max_element(v.begin(), v.end()));
  };
  for (std::size_t s = 0; s < kS; ++s) {
    print_row(kStageNames[s], stage[s]);
    if (static_cast<Stage>(s) == Stage::kPreprocess)
      for (std::size_t k = 0; k < kSteps; ++k)
        if (step_ran[k]) print_row(std::string("  ") + kPreprocessStepNames[k], step[k]);
  }
  print_row("total", total);
  if (partial) std::printf("  %zu of %d runs hit the deadline (partial results)\n", partial, b.runs);
  if (f.deadline_ms)
    std::printf("  %zu of %d runs returned after the %.1f ms deadline; overrun p50 %.3f p99 %.3f max %.3f ms\n", late,
                b.runs, *f.deadline_ms, Percentile(overrun, 50), Percentile(overrun, 99),
                *std::max_element(overrun.begin(), overrun.end()));
  if (empty) std::printf("  %zu of %d runs found no grasp\n", empty, b.runs);
  return 0;
}

Command RegisterBench(CLI::App& root, CommonFlags& f) {
  static BenchFlags b;
  CLI::App* sub = root.add_subcommand("bench", "Latency of plan(): percentiles per stage over N runs");
  AddCommonFlags(*sub, f, kAll);
  AddDepthFlags(*sub, b.depth);
  sub->add_option("--runs", b.runs, "Timed plan() calls")->capture_default_str()->check(CLI::Range(1, 1000000));
  sub->add_option("--warmup", b.warmup, "Untimed calls first (the workspace warms up)")->capture_default_str();
  sub->add_flag("--sweep-deadline", b.sweep_deadline,
                "Best grasp score against the deadline (5 ms .. 1 s, --runs each): table + <out>/deadline.png");
  return {sub, [&f] { return RunBench(f, b); }};
}

const Register kRegister(RegisterBench);

}  // namespace
}  // namespace tongs::cli
