#include "engine/deadline.h"

#include <cstdio>

#include "geometry/error.h"

namespace tongs {

void WriteChromeTrace(const std::string& path, const StageTimes& t, const std::string& label) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw IoError("cannot write trace ", path);
  std::fprintf(f, "{\"displayTimeUnit\":\"ms\",\"traceEvents\":[\n");
  std::fprintf(f, "{\"name\":\"process_name\",\"ph\":\"M\",\"pid\":1,\"args\":{\"name\":\"tongs\"}},\n");
  std::fprintf(f, "{\"name\":\"plan %s\",\"cat\":\"plan\",\"ph\":\"X\",\"pid\":1,\"tid\":1,\"ts\":0,\"dur\":%.3f}",
               label.c_str(), t.total_ms * 1e3);
  for (std::size_t s = 0; s < StageTimes::kStages; ++s) {
    if (t.ms[s] <= 0) continue;
    std::fprintf(f, ",\n{\"name\":\"%s\",\"cat\":\"stage\",\"ph\":\"X\",\"pid\":1,\"tid\":1,\"ts\":%.3f,\"dur\":%.3f}",
                 kStageNames[s], t.start_ns[s] * 1e-3, t.ms[s] * 1e3);
  }
  std::fprintf(f, "\n]}\n");
  if (std::fclose(f) != 0) throw IoError("cannot write trace ", path);
}

}  // namespace tongs
