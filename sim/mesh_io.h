// Mesh files for simulated scenes: Wavefront OBJ, STL (binary and ASCII) and PLY (ASCII, binary
// little/big endian), read by small parsers of our own, scaled into metres.
//
// Errors: a missing, unreadable, empty, truncated or malformed file throws tongs::Error with code
// kIo and a one-line message naming the file and the cause; a bad argument (scale <= 0, unknown
// extension) throws kInvalidInput. Sizes and counts in headers are checked against the bytes
// present before anything is allocated, so no input crashes a reader.
#pragma once

#include <string>
#include <string_view>

#include "geometry/config_fields.h"
#include "sim/mesh.h"

namespace tongs {

enum class MeshFormat { kAuto, kObj, kStl, kPly };
inline constexpr EnumEntry<MeshFormat> kMeshFormatNames[] = {
    {"auto", MeshFormat::kAuto}, {"obj", MeshFormat::kObj}, {"stl", MeshFormat::kStl}, {"ply", MeshFormat::kPly}};

/// Reads a mesh file and multiplies its coordinates by `scale` (e.g. 0.001 for millimetres; the
/// pybullet random objects of ../shared/data/meshes use 0.015). kAuto: from the extension.
/// Polygons are fan-triangulated; identical STL vertices are welded; degenerate faces (repeated
/// index) are dropped.
TriangleMesh LoadMesh(const std::string& path, double scale = 1.0, MeshFormat format = MeshFormat::kAuto);

/// Parses file bytes already in memory (`name` is used in error messages only).
TriangleMesh ParseMesh(std::string_view bytes, MeshFormat format, const std::string& name = "<memory>");

/// Binary STL of a mesh (for MuJoCo's virtual file system and for debugging).
std::string EncodeBinaryStl(const TriangleMesh& mesh);

}  // namespace tongs
