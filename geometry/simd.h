// Runtime ISA selection for the geometry kernels (no -march: STYLE.md §6). The AVX-512 and AVX2
// kernels (outliers.cc, normals.cc) compute exactly what their portable twins compute, so the
// choice changes speed, never results; tests force the lower paths to check that.
#pragma once

// Function multi-versioning: GCC's target_clones builds one clone per ISA and an ifunc resolver
// that picks one while the program is loaded. Under ThreadSanitizer that resolver runs before
// the sanitizer's runtime is up and the program crashes before main(), so a TSan build compiles
// the default clone alone (the kernels compute the same values either way).
#if defined(__SANITIZE_THREAD__)
#define TONGS_TARGET_CLONES(...)
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define TONGS_TARGET_CLONES(...)
#endif
#endif
#ifndef TONGS_TARGET_CLONES
#define TONGS_TARGET_CLONES(...) __attribute__((target_clones(__VA_ARGS__)))
#endif

namespace tongs {

/// The best kernel set this CPU runs (and tests allow), in increasing order.
enum class GeometryIsa { kPortable, kAvx2, kAvx512 };

/// kAvx512 with AVX-512 F/BW/DQ/VL, kAvx2 with AVX2, else kPortable; capped by the test hooks.
GeometryIsa GeometryIsaLevel();

/// GeometryIsaLevel() == kAvx512.
bool GeometryUseAvx512();

/// Tests only: caps the kernel set at `max` (kAvx512 restores the CPU check).
void ForceGeometryIsaForTest(GeometryIsa max);

/// Tests only: forces the portable kernels (true) or restores the CPU check (false).
void ForcePortableGeometryForTest(bool portable);

}  // namespace tongs
