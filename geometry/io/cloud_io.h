// Cloud input and output at the edge (DESIGN.md "Data flow", first line).
//
// Readers: PCD (ascii, binary, binary_compressed; PCL io inside geometry/io/pcd_pcl.cc only),
// PLY (ascii, binary_little_endian, binary_big_endian; own parser), depth images (16-bit PNG in
// millimetres through OpenCV, or float32/uint16 .npy) with pinhole intrinsics and T_base_camera,
// and raw arrays through the C++ API. Writers: PCD (ascii, binary, binary_compressed) and PLY
// (ascii, binary_little_endian).
//
// Every reader drops points with a non-finite coordinate (organised clouds keep their NaN
// pixels in the file; the Cloud holds only the valid ones, and ReadInfo says how many were
// dropped and what the organisation was). The Cloud's viewpoint 0 is the sensor origin: the PCD
// VIEWPOINT translation, the PLY "comment viewpoint x y z" written by WriteCloud, or
// T_base_camera's translation for depth images; all in the base frame after T_base_file.
//
// Errors: unreadable, empty, truncated or malformed files throw tongs::Error with code kIo and a
// one-line message naming the file and the cause; bad arguments throw kInvalidInput. Headers are
// validated against the file length before any body is parsed, so no input crashes a reader
// (tests/geometry/cloud_io_test.cc fuzzes truncations and byte flips, also under ASan).
// No PCL or OpenCV type appears in this header.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "geometry/cloud.h"
#include "geometry/error.h"
#include "geometry/types.h"

namespace tongs {

enum class CloudFormat { kAuto, kPcd, kPly, kDepthPng, kDepthNpy };

/// Pinhole intrinsics of a depth camera [pixels]: u = fx x/z + cx, v = fy y/z + cy.
struct Intrinsics {
  double fx = 0.0, fy = 0.0;  ///< focal lengths [px]
  double cx = 0.0, cy = 0.0;  ///< principal point [px]
};

/// A depth image, row-major, depth along the optical axis [m]; 0 or non-finite = no return.
struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> depth_m;  ///< width * height values, row v at [v * width, (v+1) * width)
  float at(int u, int v) const { return depth_m[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) + static_cast<std::size_t>(u)]; }
};

struct ReadOptions {
  CloudFormat format = CloudFormat::kAuto;  ///< kAuto: from the extension (.pcd .ply .png .npy)
  /// Maps file coordinates into the base frame; applied to points, normals and viewpoint. For a
  /// depth image this is T_base_camera.
  Isometry3 T_base_file = Isometry3::Identity();
  bool read_normals = true;  ///< take normals from the file when it has them (and all are finite)
  /// Depth images only: intrinsics (required for .png/.npy) and the PNG depth unit.
  Intrinsics intrinsics{};
  double png_depth_scale_m = 0.001;  ///< metres per PNG count (16-bit PNGs are in millimetres)
};

/// What a reader saw in the file (for tests, logs and organised-cloud handling).
struct ReadInfo {
  CloudFormat format = CloudFormat::kAuto;
  std::size_t points_in_file = 0;  ///< header POINTS / vertex count / pixels
  std::size_t dropped_non_finite = 0;  ///< points with a NaN/Inf coordinate (or zero depth)
  int width = 0, height = 0;  ///< organisation: height > 1 means an organised cloud / image
  bool had_normals = false;   ///< the file carried normal fields
  std::string encoding;       ///< "ascii", "binary", "binary_compressed", "binary_little_endian", ...
  /// For every point of the Cloud, its index in the file (row-major pixel index when organised).
  std::vector<uint32_t> source_index;
};

/// Reads a cloud file (PCD, PLY, or a depth image with options.intrinsics). Throws tongs::Error.
Cloud ReadCloud(const std::string& path, const ReadOptions& options = {}, ReadInfo* info = nullptr);

/// Reads a depth image: 16-bit PNG (counts * png_depth_scale_m) or .npy (float32 metres,
/// float64 metres or uint16 millimetres), shape (H, W).
DepthImage ReadDepthImage(const std::string& path, double png_depth_scale_m = 0.001);

/// Writes a depth image: .png as 16-bit counts round(depth / png_depth_scale_m) (0 = no return,
/// saturated at 65535), .npy as float32 metres. Throws tongs::Error(kIo) on failure.
void WriteDepthImage(const DepthImage& depth, const std::string& path, double png_depth_scale_m = 0.001);

/// Back-projects every pixel with finite depth > 0 through K and maps it by T_base_camera.
/// Viewpoint 0 = T_base_camera.translation(). info (optional) gets organisation + pixel indices.
Cloud CloudFromDepth(const DepthImage& depth, const Intrinsics& K, const Isometry3& T_base_camera,
                     ReadInfo* info = nullptr);

/// Raw arrays: points_xyz is n rows of (x, y, z) [m], normals_xyz (optional, may be empty) the
/// same layout. Rows with a non-finite coordinate are dropped; viewpoint becomes viewpoint 0.
Cloud CloudFromArrays(std::span<const float> points_xyz, std::span<const float> normals_xyz = {},
                      const Vec3f& viewpoint = Vec3f::Zero(), ReadInfo* info = nullptr);

enum class PcdEncoding { kAscii, kBinary, kBinaryCompressed };
enum class PlyEncoding { kAscii, kBinaryLittleEndian };

struct WriteOptions {
  CloudFormat format = CloudFormat::kAuto;  ///< kAuto: from the extension (.pcd or .ply)
  PcdEncoding pcd = PcdEncoding::kBinaryCompressed;
  PlyEncoding ply = PlyEncoding::kBinaryLittleEndian;
};

/// Writes x y z (+ normal and curvature when cloud.has_normals()) and viewpoint 0. Throws
/// tongs::Error(kIo) when the file cannot be written. Multi-view clouds keep only viewpoint 0.
void WriteCloud(const Cloud& cloud, const std::string& path, const WriteOptions& options = {});

namespace io_detail {
// Implemented in geometry/io/pcd_pcl.cc (the only PCL translation unit).
Cloud ReadPcd(const std::string& path, const ReadOptions& options, ReadInfo* info);
void WritePcd(const Cloud& cloud, const std::string& path, PcdEncoding encoding);
// geometry/io/ply.cc
Cloud ReadPly(const std::string& path, const ReadOptions& options, ReadInfo* info);
void WritePly(const Cloud& cloud, const std::string& path, PlyEncoding encoding);
// geometry/io/cloud_io.cc: whole-file read with a clear error; shared by the readers.
std::string ReadFileBytes(const std::string& path);
}  // namespace io_detail

}  // namespace tongs
