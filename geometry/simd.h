// Runtime ISA selection for the geometry kernels (no -march: STYLE.md §6). The AVX-512 and AVX2
// kernels (outliers.cc, normals.cc) compute exactly what their portable twins compute, so the
// choice changes speed, never results; tests force the lower paths to check that.
#pragma once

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
