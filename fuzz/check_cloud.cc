// Cloud readers: PCD (ascii / binary / binary_compressed), PLY, depth PNG and .npy. The bytes are
// the file; ReadCloud is called as `tongs detect --input FILE` calls it (format from the
// extension, normals read, identity T_base_file; depth images with fixed Kinect-like intrinsics).
#include <cmath>
#include <string>

#include "fuzz/check_common.h"
#include "geometry/io/cloud_io.h"

namespace tongs::fuzz {
namespace {

// The reader contract (geometry/io/cloud_io.h): finite points, counts that add up, a source
// index per point, one finite viewpoint.
void CheckCloud(std::string_view target, const Cloud& c, const ReadInfo& info) {
  auto fail = [&](const std::string& why) { Finding(target, why); };
  const std::size_t n = c.size();
  if (n + info.dropped_non_finite != info.points_in_file)
    fail("size " + std::to_string(n) + " + dropped " + std::to_string(info.dropped_non_finite) +
         " != points_in_file " + std::to_string(info.points_in_file));
  if (c.x.size() < n || c.y.size() < n || c.z.size() < n || c.nx.size() < n || c.ny.size() < n || c.nz.size() < n ||
      c.curvature.size() < n || c.view_index.size() < n)
    fail("a column is shorter than size()");
  for (std::size_t i = 0; i < n; ++i) {
    if (!(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i])))
      fail("non-finite point " + std::to_string(i));
    if (c.has_normals() && !(std::isfinite(c.nx[i]) && std::isfinite(c.ny[i]) && std::isfinite(c.nz[i])))
      fail("non-finite normal " + std::to_string(i));
    if (c.view_index[i] >= c.viewpoints.size()) fail("view_index out of range at " + std::to_string(i));
  }
  if (c.viewpoints.size() != 1) fail("expected exactly one viewpoint, got " + std::to_string(c.viewpoints.size()));
  if (!c.viewpoints[0].allFinite()) fail("non-finite viewpoint");
  if (info.source_index.size() != n) fail("source_index has " + std::to_string(info.source_index.size()) + " entries");
  for (std::size_t i = 0; i < n; ++i) {
    if (info.source_index[i] >= info.points_in_file) fail("source_index beyond points_in_file");
    if (i > 0 && info.source_index[i] <= info.source_index[i - 1]) fail("source_index not increasing");
  }
  if (info.width < 0 || info.height < 0) fail("negative organisation");
}

bool ReadAndCheck(std::string_view target, const char* file, const uint8_t* data, size_t size,
                  const ReadOptions& options) {
  const std::string path = detail::ScratchFile(file, data, size);
  return detail::GuardReader(target, [&] {
    ReadInfo info;
    const Cloud c = ReadCloud(path, options, &info);
    CheckCloud(target, c, info);
    if (options.format == CloudFormat::kDepthPng || options.format == CloudFormat::kDepthNpy) {
      // Organised: one pixel per file point, every kept point in front of the camera.
      if (static_cast<std::size_t>(info.width) * static_cast<std::size_t>(info.height) != info.points_in_file)
        Finding(target, "width*height != pixels");
      for (std::size_t i = 0; i < c.size(); ++i)
        if (!(c.z[i] > 0)) Finding(target, "depth point with z <= 0");
    }
  });
}

ReadOptions DepthOptions(CloudFormat f) {
  ReadOptions o;
  o.format = f;
  o.intrinsics = {525.0, 525.0, 319.5, 239.5};  // Kinect-like, as the simulator's camera
  return o;
}

}  // namespace

bool FuzzPcd(const uint8_t* data, size_t size) {
  ReadOptions o;
  o.format = CloudFormat::kPcd;
  return ReadAndCheck("pcd", "in.pcd", data, size, o);
}

bool FuzzPly(const uint8_t* data, size_t size) {
  ReadOptions o;
  o.format = CloudFormat::kPly;
  return ReadAndCheck("ply", "in.ply", data, size, o);
}

bool FuzzDepthPng(const uint8_t* data, size_t size) {
  return ReadAndCheck("depth_png", "in.png", data, size, DepthOptions(CloudFormat::kDepthPng));
}

bool FuzzDepthNpy(const uint8_t* data, size_t size) {
  return ReadAndCheck("depth_npy", "in.npy", data, size, DepthOptions(CloudFormat::kDepthNpy));
}

}  // namespace tongs::fuzz
