// The Planner inside a fixed-rate perception loop beside a 1 kHz control thread.
//
// A real-time control loop must never wait for perception. Here the control thread ticks at
// 1 kHz on its own std::thread and takes the latest grasp with try_lock (it never waits: if the
// perception thread is publishing at that instant, it keeps the grasp it has), and measures its
// own wake-up jitter;
// the perception thread plans at 10 Hz with a deadline shorter than its period, over a stream of
// frames (the demo scene re-rendered with fresh sensor noise each frame), and counts deadline
// misses. Usage: example_realtime_loop [seconds=5] [rate_hz=10] [deadline_ms=90] [threads=1]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <thread>
#include <vector>

#include "engine/planner.h"
#include "sim/render.h"

using Clock = std::chrono::steady_clock;

namespace {

struct Slot {
  tongs::Isometry3 T_base_grasp = tongs::Isometry3::Identity();
  float score = 0;
  uint64_t frame = 0;
};

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 5.0;
  const double rate_hz = argc > 2 ? std::atof(argv[2]) : 10.0;
  const double deadline_ms = argc > 3 ? std::atof(argv[3]) : 90.0;  // the 206k-point demo frame: preprocessing alone is ~65 ms on 1 thread here
  const int threads = argc > 4 ? std::atoi(argv[4]) : 1;

  // A stream of frames: same scene, new sensor noise per frame (rendered up front, like a driver's
  // ring buffer, so rendering does not count against the planner).
  constexpr int kFrames = 8;
  const tongs::DemoFrame base = tongs::MakeDemoFrame(1);
  std::vector<tongs::Cloud> frames;
  for (int i = 0; i < kFrames; ++i) frames.push_back(tongs::Render(base.scene, base.camera, 100 + i).cloud);

  tongs::PlannerConfig cfg = tongs::PlannerConfig::ForMode(tongs::Mode::kImproved);
  cfg.threads = threads;
  tongs::Planner planner(cfg);

  Slot latest;                 // guarded by latest_mutex; the planner holds it only to copy a Slot
  std::mutex latest_mutex;
  std::atomic<bool> stop{false};

  // 1 kHz control thread: wakes on absolute deadlines, reads the latest grasp, records lateness.
  std::vector<double> late_us;
  late_us.reserve(static_cast<std::size_t>(seconds * 1000) + 16);
  uint64_t seen_frames = 0;
  std::thread control([&] {
    auto next = Clock::now();
    while (!stop.load(std::memory_order_relaxed)) {
      next += std::chrono::microseconds(1000);
      std::this_thread::sleep_until(next);
      late_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - next).count());
      if (latest_mutex.try_lock()) {
        const Slot mine = latest;
        latest_mutex.unlock();
        seen_frames = std::max(seen_frames, mine.frame);
      }
    }
  });

  // 10 Hz perception loop on this thread.
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate_hz));
  const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  int plans = 0, misses = 0, partial = 0, with_grasps = 0, overruns = 0;
  std::vector<double> plan_ms;
  auto next = Clock::now();
  while (Clock::now() < end) {
    const tongs::Cloud& c = frames[static_cast<std::size_t>(plans % kFrames)];
    const auto t0 = Clock::now();
    const tongs::Result& r = planner.plan({c.view(), c.viewpoints[0]}, tongs::Deadline::In(deadline_ms));
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    plan_ms.push_back(ms);
    misses += ms > deadline_ms;
    partial += r.partial;
    if (!r.grasps.empty()) {
      ++with_grasps;
      const Slot s{r.grasps[0].T_base_grasp, r.grasps[0].score, static_cast<uint64_t>(plans + 1)};
      std::lock_guard<std::mutex> lock(latest_mutex);
      latest = s;
    }
    ++plans;
    next += period;
    if (Clock::now() > next) {
      ++overruns;
      next = Clock::now();
    }
    std::this_thread::sleep_until(next);
  }
  stop = true;
  control.join();

  std::sort(late_us.begin(), late_us.end());
  std::sort(plan_ms.begin(), plan_ms.end());
  auto pct = [](const std::vector<double>& v, double p) {
    return v.empty() ? 0.0 : v[std::min(v.size() - 1, static_cast<std::size_t>(p / 100.0 * static_cast<double>(v.size())))];
  };
  std::printf("perception: %d plans at %.0f Hz, deadline %.0f ms: p50 %.1f ms, p99 %.1f ms, max %.1f ms; "
              "%d over the deadline, %d partial, %d with grasps, %d period overruns\n",
              plans, rate_hz, deadline_ms, pct(plan_ms, 50), pct(plan_ms, 99), plan_ms.empty() ? 0 : plan_ms.back(),
              misses, partial, with_grasps, overruns);
  std::printf("control: %zu ticks at 1 kHz, wake-up lateness p50 %.0f us, p99 %.0f us, max %.0f us; "
              "latest grasp from frame %llu\n",
              late_us.size(), pct(late_us, 50), pct(late_us, 99), late_us.empty() ? 0 : late_us.back(),
              static_cast<unsigned long long>(seen_frames));
  return 0;
}
