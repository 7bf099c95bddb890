// tongs fault-campaign: the robot fault campaign of robot/fault_campaign.h. Seeded, randomised
// faults (link drops, stalls, truncated and reordered packets, protective stops, controller
// disconnects, gripper faults, stalled or dropped gripper server, no object) at random moments
// of a pick against the loopback UR controller and Robotiq gripper; every episode must end in a
// safe state within the bound. Prints episodes, faults injected by kind, and the median / p99 /
// worst time to safe state. Exit status 1 when an episode failed.
#include <cstdio>

#include <nlohmann/json.hpp>

#include "cli.h"
#include "robot/fault_campaign.h"

namespace tongs::cli {
namespace {

Command RegisterFaultCampaign(CLI::App& root, CommonFlags& f) {
  static robot::CampaignConfig c;
  static bool quiet = false;
  CLI::App* sub = root.add_subcommand("fault-campaign", "Randomised robot fault campaign against the loopback controllers");
  sub->add_option("--episodes", c.episodes, "Episodes to run")->capture_default_str()->check(CLI::Range(1, 10000000));
  sub->add_option("--seed", c.seed, "Seed of the fault schedule")->capture_default_str();
  sub->add_option("--max-faults", c.max_faults, "Faults per episode are drawn from 0..N")->capture_default_str()->check(CLI::Range(0, 10));
  sub->add_option("--fault-window-s", c.fault_window_s, "Faults land in [0, window] after the pick starts [s]")
      ->capture_default_str()->check(CLI::PositiveNumber);
  sub->add_option("--episode-bound-s", c.episode_bound_s, "Time by which an episode must be at rest [s]")
      ->capture_default_str()->check(CLI::PositiveNumber);
  sub->add_option("--speed-scale", c.speed_scale, "Simulated motion speed-up")->capture_default_str()->check(CLI::Range(1.0, 1000.0));
  sub->add_flag("--quiet", quiet, "No per-episode progress");
  AddCommonFlags(*sub, f, kJson);
  return {sub, [&f] {
            const int every = std::max(1, c.episodes / 20);
            const robot::CampaignReport r = robot::RunFaultCampaign(c, [&](const robot::EpisodeResult& e) {
              if (!e.safe) std::fprintf(stderr, "episode %d FAILED: %s\n", e.index, e.violation.c_str());
              if (!quiet && !f.json && ((e.index + 1) % every == 0 || e.index + 1 == c.episodes)) {
                std::printf("fault-campaign: %d / %d episodes\n", e.index + 1, c.episodes);
                std::fflush(stdout);
              }
            });
            if (f.json) {
              nlohmann::json by_kind = nlohmann::json::object();
              for (const auto& k : robot::kFaultKindNames) by_kind[k.name] = r.injected[static_cast<size_t>(k.value)];
              nlohmann::json j = {{"episodes", r.episodes},
                                  {"seed", c.seed},
                                  {"safe", r.safe},
                                  {"succeeded", r.succeeded},
                                  {"aborted_safe", r.aborted_safe},
                                  {"executor_unconfirmed", r.executor_unconfirmed},
                                  {"failed", r.failures.size()},
                                  {"faults_injected", by_kind},
                                  {"outcomes", r.outcomes},
                                  {"episodes_with_fault", r.time_to_safe_s.size()},
                                  {"time_to_safe_s", {{"median", r.median_time_to_safe_s},
                                                      {"p99", r.p99_time_to_safe_s},
                                                      {"worst", r.worst_time_to_safe_s}}},
                                  {"wall_s", r.wall_s}};
              std::printf("%s\n", j.dump().c_str());
            } else {
              std::printf("seed %llu, max %d faults per episode in the first %.2f s, bound %.1f s, speed x%.0f\n",
                          static_cast<unsigned long long>(c.seed), c.max_faults, c.fault_window_s, c.episode_bound_s,
                          c.speed_scale);
              std::printf("%s", r.Summary().c_str());
            }
            return r.failures.empty() ? 0 : 1;
          }};
}

const Register kRegister(RegisterFaultCampaign);

}  // namespace
}  // namespace tongs::cli
