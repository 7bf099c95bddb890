// Deadlines and stage timing for plan() (DESIGN.md "Real time").
#pragma once

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>

#include "geometry/deadline.h"

namespace tongs {

/// The named stages of plan(), in pipeline order (HCR'18 §3.1 -> §3.3).
enum class Stage : uint8_t {
  kInput, kPreprocess, kIndex, kSample, kGridSearch, kEncode, kScore, kSelect, kCount
};
inline constexpr std::array<const char*, static_cast<std::size_t>(Stage::kCount)> kStageNames = {
    "input", "preprocess", "index", "sample+frames", "grid+collision", "encode", "score", "select"};

/// Per-stage wall times of one plan() call, plus the spans for a Chrome trace.
struct StageTimes {
  static constexpr std::size_t kStages = static_cast<std::size_t>(Stage::kCount);
  std::array<double, kStages> ms{};           ///< wall time per stage [ms] (0 if skipped)
  std::array<int64_t, kStages> start_ns{};    ///< start relative to the call's start [ns]
  double total_ms = 0;                        ///< whole plan() call [ms]
  Clock::time_point call_start{};

  double operator[](Stage s) const { return ms[static_cast<std::size_t>(s)]; }
  void Reset() { *this = StageTimes{}; }
};

/// RAII: records the wall time of one stage into StageTimes.
class ScopedStage {
 public:
  ScopedStage(StageTimes& t, Stage s) : t_(t), s_(static_cast<std::size_t>(s)), start_(Clock::now()) {}
  ~ScopedStage() {
    const auto end = Clock::now();
    // A stage run in chunks keeps the start of its first chunk (the trace spans all of them).
    if (t_.ms[s_] == 0)
      t_.start_ns[s_] = std::chrono::duration_cast<std::chrono::nanoseconds>(start_ - t_.call_start).count();
    t_.ms[s_] += std::chrono::duration<double, std::milli>(end - start_).count();
  }
  ScopedStage(const ScopedStage&) = delete;
  ScopedStage& operator=(const ScopedStage&) = delete;

 private:
  StageTimes& t_;
  std::size_t s_;
  Clock::time_point start_;
};

/// Writes one call's stages as a Chrome trace (chrome://tracing, Perfetto): complete events
/// ("ph":"X") in microseconds. Throws tongs::Error(kIo) if the file cannot be written.
void WriteChromeTrace(const std::string& path, const StageTimes& t, const std::string& label);

}  // namespace tongs
