// main() of tongs_geometry_bench (all bench/geometry_*.cc files link into one binary; exactly one
// of them defines it).
#include <benchmark/benchmark.h>

BENCHMARK_MAIN();
