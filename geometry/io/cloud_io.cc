#include "geometry/io/cloud_io.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <limits>

#include "geometry/error.h"
#include "geometry/io/io_internal.h"

namespace tongs {
namespace io_detail {

std::string LowerExtension(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot);
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return e;
}

std::string ReadFileBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw IoError(path, ": cannot open (", std::strerror(errno), ")");
  const std::streamoff size = f.tellg();
  if (size < 0) throw IoError(path, ": cannot determine file size");
  if (size == 0) throw IoError(path, ": file is empty");
  std::string bytes(static_cast<std::size_t>(size), '\0');
  f.seekg(0);
  if (!f.read(bytes.data(), size)) throw IoError(path, ": read failed");
  return bytes;
}

}  // namespace io_detail

namespace {

CloudFormat ResolveFormat(CloudFormat f, const std::string& path) {
  if (f != CloudFormat::kAuto) return f;
  const std::string e = io_detail::LowerExtension(path);
  if (e == ".pcd") return CloudFormat::kPcd;
  if (e == ".ply") return CloudFormat::kPly;
  if (e == ".png") return CloudFormat::kDepthPng;
  if (e == ".npy") return CloudFormat::kDepthNpy;
  throw InvalidInput(path, ": unknown cloud format '", e, "' (expected .pcd, .ply, .png or .npy)");
}

}  // namespace

Cloud ReadCloud(const std::string& path, const ReadOptions& options, ReadInfo* info) {
  if (info) *info = ReadInfo{};
  const CloudFormat f = ResolveFormat(options.format, path);
  switch (f) {
    case CloudFormat::kPcd: return io_detail::ReadPcd(path, options, info);
    case CloudFormat::kPly: return io_detail::ReadPly(path, options, info);
    case CloudFormat::kDepthPng:
    case CloudFormat::kDepthNpy: {
      const Intrinsics& K = options.intrinsics;
      TONGS_CHECK(K.fx > 0 && K.fy > 0 && std::isfinite(K.cx) && std::isfinite(K.cy),
                  path, ": depth image needs intrinsics fx, fy > 0, got fx=", K.fx, " fy=", K.fy);
      const DepthImage d = ReadDepthImage(path, options.png_depth_scale_m);
      Cloud c = CloudFromDepth(d, K, options.T_base_file, info);
      if (info) info->format = f;
      return c;
    }
    case CloudFormat::kAuto: break;
  }
  throw InvalidInput(path, ": unknown cloud format");
}

Cloud CloudFromDepth(const DepthImage& depth, const Intrinsics& K, const Isometry3& T_base_camera, ReadInfo* info) {
  TONGS_CHECK(depth.width >= 0 && depth.height >= 0 &&
                  depth.depth_m.size() == static_cast<std::size_t>(depth.width) * static_cast<std::size_t>(depth.height),
              "CloudFromDepth: depth_m has ", depth.depth_m.size(), " values for ", depth.width, "x", depth.height);
  TONGS_CHECK(K.fx > 0 && K.fy > 0 && std::isfinite(K.fx) && std::isfinite(K.fy) && std::isfinite(K.cx) &&
                  std::isfinite(K.cy),
              "CloudFromDepth: intrinsics must be finite with fx, fy > 0, got fx=", K.fx, " fy=", K.fy);
  TONGS_CHECK(T_base_camera.matrix().allFinite(), "CloudFromDepth: T_base_camera must be finite");
  const std::size_t n = depth.depth_m.size();
  const double ifx = 1.0 / K.fx, ify = 1.0 / K.fy;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // Camera frame first, then one transform (BuildCloud) so the viewpoint is T_base_camera's origin.
  Cloud c = io_detail::BuildCloud(n, false, Vec3f::Zero(), T_base_camera, info, [&](std::size_t i, float* p, float*) {
    const float z = depth.depth_m[i];
    if (!(std::isfinite(z) && z > 0.0f)) {
      p[0] = p[1] = p[2] = nan;
      return;
    }
    const int u = static_cast<int>(i % static_cast<std::size_t>(depth.width));
    const int v = static_cast<int>(i / static_cast<std::size_t>(depth.width));
    p[0] = static_cast<float>((u - K.cx) * ifx * z);
    p[1] = static_cast<float>((v - K.cy) * ify * z);
    p[2] = z;
  });
  if (info) {
    info->width = depth.width;
    info->height = depth.height;
    info->format = CloudFormat::kDepthNpy;
    info->encoding = "depth";
  }
  return c;
}

Cloud CloudFromArrays(std::span<const float> points_xyz, std::span<const float> normals_xyz, const Vec3f& viewpoint,
                      ReadInfo* info) {
  TONGS_CHECK(points_xyz.size() % 3 == 0, "CloudFromArrays: points_xyz size must be a multiple of 3, got ",
              points_xyz.size());
  const std::size_t n = points_xyz.size() / 3;
  TONGS_CHECK(normals_xyz.empty() || normals_xyz.size() == points_xyz.size(),
              "CloudFromArrays: normals_xyz must be empty or match points_xyz, got ", normals_xyz.size(), " vs ",
              points_xyz.size());
  TONGS_CHECK(viewpoint.allFinite(), "CloudFromArrays: viewpoint must be finite");
  TONGS_CHECK(n < std::numeric_limits<uint32_t>::max(), "CloudFromArrays: too many points, n = ", n);
  const bool with_normals = !normals_xyz.empty();
  Cloud c = io_detail::BuildCloud(n, with_normals, viewpoint, Isometry3::Identity(), info,
                                  [&](std::size_t i, float* p, float* q) {
                                    for (int a = 0; a < 3; ++a) p[a] = points_xyz[3 * i + a];
                                    if (with_normals)
                                      for (int a = 0; a < 3; ++a) q[a] = normals_xyz[3 * i + a];
                                  });
  if (info) {
    info->width = static_cast<int>(std::min<std::size_t>(n, std::numeric_limits<int>::max()));
    info->height = 1;
    info->encoding = "arrays";
  }
  return c;
}

void WriteCloud(const Cloud& cloud, const std::string& path, const WriteOptions& options) {
  CloudFormat f = options.format;
  if (f == CloudFormat::kAuto) {
    const std::string e = io_detail::LowerExtension(path);
    if (e == ".pcd") f = CloudFormat::kPcd;
    else if (e == ".ply") f = CloudFormat::kPly;
    else throw InvalidInput(path, ": cannot write format '", e, "' (expected .pcd or .ply)");
  }
  if (f == CloudFormat::kPcd) return io_detail::WritePcd(cloud, path, options.pcd);
  if (f == CloudFormat::kPly) return io_detail::WritePly(cloud, path, options.ply);
  throw InvalidInput(path, ": WriteCloud supports PCD and PLY only");
}

}  // namespace tongs
