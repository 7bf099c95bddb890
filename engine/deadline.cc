#include "engine/deadline.h"

#include <algorithm>
#include <cstdio>

#include "geometry/error.h"

namespace tongs {

void StageTimes::Add(Stage s, Clock::time_point start, Clock::time_point end, uint8_t step) {
  const int64_t b = std::chrono::duration_cast<std::chrono::nanoseconds>(start - call_start).count();
  const int64_t e = std::chrono::duration_cast<std::chrono::nanoseconds>(end - call_start).count();
  if (step == 0) ms[static_cast<std::size_t>(s)] += std::chrono::duration<double, std::milli>(end - start).count();
  // The chunks of one stage that follow each other (e.g. the neighbour lists and the images of
  // one encode chunk) are one span; past the capacity, the last span grows over the rest.
  Span* last = num_spans > 0 ? &spans[num_spans - 1] : nullptr;
  if (last && (num_spans == kMaxSpans || (step == 0 && last->stage == s && last->step == 0))) {
    last->dur_ns = std::max(last->dur_ns, e - last->start_ns);
    return;
  }
  spans[num_spans++] = Span{s, step, b, e - b};
}

void WriteChromeTrace(const std::string& path, const StageTimes& t, const std::string& label) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw IoError("cannot write trace ", path);
  std::fprintf(f, "{\"displayTimeUnit\":\"ms\",\"traceEvents\":[\n");
  std::fprintf(f, "{\"name\":\"process_name\",\"ph\":\"M\",\"pid\":1,\"args\":{\"name\":\"tongs\"}},\n");
  std::fprintf(f, "{\"name\":\"plan %s\",\"cat\":\"plan\",\"ph\":\"X\",\"pid\":1,\"tid\":1,\"ts\":0,\"dur\":%.3f}",
               label.c_str(), t.total_ms * 1e3);
  for (std::size_t k = 0; k < t.num_spans; ++k) {
    const StageTimes::Span& sp = t.spans[k];
    const char* name = sp.step > 0 ? kPreprocessStepNames[sp.step - 1u] : kStageNames[static_cast<std::size_t>(sp.stage)];
    std::fprintf(f, ",\n{\"name\":\"%s\",\"cat\":\"%s\",\"ph\":\"X\",\"pid\":1,\"tid\":1,\"ts\":%.3f,\"dur\":%.3f}",
                 name, sp.step > 0 ? "step" : "stage", static_cast<double>(sp.start_ns) * 1e-3,
                 static_cast<double>(sp.dur_ns) * 1e-3);
  }
  std::fprintf(f, "\n]}\n");
  if (std::fclose(f) != 0) throw IoError("cannot write trace ", path);
}

}  // namespace tongs
