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

/// The steps of the preprocess stage (HCR'18 §3.1), drawn inside it in a trace.
inline constexpr std::array<const char*, 5> kPreprocessStepNames = {"crop", "voxel", "outliers", "plane", "normals"};

/// Per-stage wall times of one plan() call, plus the spans for a Chrome trace.
struct StageTimes {
  static constexpr std::size_t kStages = static_cast<std::size_t>(Stage::kCount);
  /// One interval of a stage (a stage that runs in chunks has one span per chunk; consecutive
  /// spans of one stage are one), or with step > 0 preprocessing step kPreprocessStepNames[step - 1].
  struct Span {
    Stage stage = Stage::kInput;
    uint8_t step = 0;
    int64_t start_ns = 0, dur_ns = 0;  ///< relative to the call's start
  };
  static constexpr std::size_t kMaxSpans = 96;  ///< beyond it a stage's spans merge into its last

  std::array<double, kStages> ms{};           ///< wall time per stage [ms] (0 if skipped)
  double total_ms = 0;                        ///< whole plan() call [ms]
  Clock::time_point call_start{};
  std::array<Span, kMaxSpans> spans{};        ///< in time order (no allocation)
  std::size_t num_spans = 0;

  double operator[](Stage s) const { return ms[static_cast<std::size_t>(s)]; }
  void Reset() { *this = StageTimes{}; }
  /// Records [start, end) of stage s (ScopedStage does; step > 0 for a preprocessing step).
  void Add(Stage s, Clock::time_point start, Clock::time_point end, uint8_t step = 0);
};

/// RAII: records the wall time of one stage into StageTimes.
class ScopedStage {
 public:
  ScopedStage(StageTimes& t, Stage s) : t_(t), s_(s), start_(Clock::now()) {}
  ~ScopedStage() { t_.Add(s_, start_, Clock::now()); }
  ScopedStage(const ScopedStage&) = delete;
  ScopedStage& operator=(const ScopedStage&) = delete;

 private:
  StageTimes& t_;
  Stage s_;
  Clock::time_point start_;
};

/// Writes one call as a Chrome trace (chrome://tracing, Perfetto): the call, each span of its
/// stages and the preprocessing steps inside their stage, as complete events ("ph":"X") in
/// microseconds. Throws tongs::Error(kIo) if the file cannot be written.
void WriteChromeTrace(const std::string& path, const StageTimes& t, const std::string& label);

}  // namespace tongs
