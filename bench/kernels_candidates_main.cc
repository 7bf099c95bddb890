// main() of tongs_kernels_bench (all bench/kernels_*.cc files link into one binary; exactly one
// of them may define it).
#include <benchmark/benchmark.h>

BENCHMARK_MAIN();
