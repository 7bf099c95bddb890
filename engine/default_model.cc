// The embedded default model: models/default.tnn, linked into the binary with the assembler's
// .incbin (fast to build, no 14 MB C array to compile), so a fresh clone detects grasps with no
// file at run time. CMake defines TONGS_DEFAULT_MODEL_FILE when the model exists.
#include <cstdint>
#include <span>

#include "engine/planner.h"

#ifdef TONGS_DEFAULT_MODEL_FILE
#define TONGS_STR2(x) #x
#define TONGS_STR(x) TONGS_STR2(x)
__asm__(".section .rodata\n"
        ".balign 64\n"
        ".global tongs_default_model_begin\n"
        "tongs_default_model_begin:\n"
        ".incbin \"" TONGS_STR(TONGS_DEFAULT_MODEL_FILE) "\"\n"
        ".global tongs_default_model_end\n"
        "tongs_default_model_end:\n"
        ".previous\n");
extern "C" const uint8_t tongs_default_model_begin[];
extern "C" const uint8_t tongs_default_model_end[];
#endif

namespace tongs {

std::span<const uint8_t> EmbeddedDefaultModel() {
#ifdef TONGS_DEFAULT_MODEL_FILE
  return {tongs_default_model_begin, static_cast<std::size_t>(tongs_default_model_end - tongs_default_model_begin)};
#else
  return {};
#endif
}

}  // namespace tongs
