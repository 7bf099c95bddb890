// libFuzzer entry point of one target: the build compiles this file once per target with
// TONGS_FUZZ_TARGET set to the check function (fuzz/CMakeLists.txt).
#include <cstddef>
#include <cstdint>

#include "fuzz/targets.h"

#ifndef TONGS_FUZZ_TARGET
#error "TONGS_FUZZ_TARGET must name a check function of fuzz/targets.h"
#endif

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)tongs::fuzz::TONGS_FUZZ_TARGET(data, size);
  return 0;
}
