// Runtime ISA selection for the geometry kernels (no -march: STYLE.md §6). The AVX-512 kernels
// (outliers.cc, normals.cc) compute exactly what their portable twins compute, so the choice
// changes speed, never results; tests force the portable path to check that.
#pragma once

namespace tongs {

/// True when the CPU has AVX-512 F/BW/DQ/VL and the portable path is not forced.
bool GeometryUseAvx512();

/// Tests only: forces the portable kernels (true) or restores the CPU check (false).
void ForcePortableGeometryForTest(bool portable);

}  // namespace tongs
