// PLY reader and writer (own parser, geometry/io/ply_format.h: PCL's PLY reader prints and
// tolerates too much to be the place where malformed input is turned into errors). Supports
// ascii, binary_little_endian and binary_big_endian, any scalar property types, list properties
// (skipped), elements before and after "vertex". Every read is bounds-checked against the file
// length.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "geometry/io/io_internal.h"
#include "geometry/io/ply_format.h"

namespace tongs::io_detail {

Cloud ReadPly(const std::string& path, const ReadOptions& options, ReadInfo* info) {
  const std::string bytes = ReadFileBytes(path);
  const ply::Header h = ply::ParseHeader(bytes, path);
  auto fail = [&](const std::string& why) -> Error { return IoError(path, ": invalid PLY header: ", why); };
  int vertex = -1;
  for (std::size_t k = 0; k < h.elements.size(); ++k)
    if (h.elements[k].name == "vertex") vertex = static_cast<int>(k);
  if (vertex < 0) throw fail("no vertex element");
  const ply::Element& ve = h.elements[static_cast<std::size_t>(vertex)];
  const int ix[6] = {ve.Scalar("x"),  ve.Scalar("y"),  ve.Scalar("z"),
                     ve.Scalar("nx", "normal_x"), ve.Scalar("ny", "normal_y"), ve.Scalar("nz", "normal_z")};
  const bool vertex_lists = std::any_of(ve.props.begin(), ve.props.end(), [](const ply::Property& p) { return p.is_list(); });
  if (ix[0] < 0 || ix[1] < 0 || ix[2] < 0) throw fail("vertex needs x, y, z scalar properties");
  if (ve.count >= std::numeric_limits<uint32_t>::max()) throw fail("too many vertices");
  // Size check before allocating: binary scalar vertices have a fixed stride; an ascii value
  // needs at least two bytes.
  const std::size_t body = bytes.size() - h.body;
  const bool ascii = h.format == ply::Format::kAscii;
  if (!vertex_lists) {
    std::size_t stride = 0;
    for (const auto& p : ve.props) stride += ascii ? 2 : ply::SizeOf(p.type);
    if (ve.count * stride > body + (ascii ? 1 : 0))
      throw IoError(path, ": truncated PLY: ", ve.count, " vertices need ", ve.count * stride, " bytes, file has ", body);
  } else if (ve.count > body) {
    throw IoError(path, ": truncated PLY: ", ve.count, " vertices in ", body, " bytes");
  }

  ply::Body rd(bytes, h, path);
  for (int k = 0; k < vertex; ++k)
    for (uint64_t r = 0; r < h.elements[static_cast<std::size_t>(k)].count; ++r)
      rd.SkipEntry(h.elements[static_cast<std::size_t>(k)]);

  const std::size_t n = static_cast<std::size_t>(ve.count);
  const bool file_normals = ix[3] >= 0 && ix[4] >= 0 && ix[5] >= 0;
  const bool with_normals = options.read_normals && file_normals;
  std::vector<float> vals(n * 6, 0.0f);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t p = 0; p < ve.props.size(); ++p) {
      const ply::Property& pr = ve.props[p];
      if (pr.is_list()) {
        rd.Skip(pr.type, rd.ListLength(pr.list_count));
        continue;
      }
      const double v = rd.Next(pr.type);
      for (int a = 0; a < 6; ++a)
        if (ix[a] == static_cast<int>(p)) vals[i * 6 + static_cast<std::size_t>(a)] = static_cast<float>(v);
    }
  }
  Cloud c = BuildCloud(n, with_normals, h.viewpoint.value_or(Vec3f::Zero()), options.T_base_file, info,
                       [&](std::size_t i, float* p, float* q) {
                         for (int a = 0; a < 3; ++a) p[a] = vals[i * 6 + static_cast<std::size_t>(a)];
                         for (int a = 0; a < 3; ++a) q[a] = vals[i * 6 + 3 + static_cast<std::size_t>(a)];
                       });
  if (info) {
    info->format = CloudFormat::kPly;
    info->width = static_cast<int>(n);
    info->height = 1;
    info->had_normals = file_normals;
    info->encoding = ascii ? "ascii"
                     : h.format == ply::Format::kBinaryLittleEndian ? "binary_little_endian"
                                                                    : "binary_big_endian";
  }
  return c;
}

void WritePly(const Cloud& cloud, const std::string& path, PlyEncoding encoding) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw IoError(path, ": cannot open for writing (", std::strerror(errno), ")");
  const bool normals = cloud.has_normals();
  const Vec3f vp = cloud.viewpoints.empty() ? Vec3f::Zero() : cloud.viewpoints[0];
  std::ostringstream h;
  h.precision(9);
  h << "ply\nformat " << (encoding == PlyEncoding::kAscii ? "ascii" : "binary_little_endian") << " 1.0\n"
    << "comment written by tongs\n"
    << "comment viewpoint " << vp.x() << ' ' << vp.y() << ' ' << vp.z() << '\n'
    << "element vertex " << cloud.size() << '\n'
    << "property float x\nproperty float y\nproperty float z\n";
  if (normals) h << "property float nx\nproperty float ny\nproperty float nz\nproperty float curvature\n";
  h << "end_header\n";
  f << h.str();
  const float* cols[7] = {cloud.x.data(), cloud.y.data(), cloud.z.data(), cloud.nx.data(), cloud.ny.data(),
                          cloud.nz.data(), cloud.curvature.data()};
  const int nf = normals ? 7 : 3;
  if (encoding == PlyEncoding::kAscii) {
    char buf[32];
    std::string line;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      line.clear();
      for (int k = 0; k < nf; ++k) {
        // Shortest round-trip representation: ascii output reads back bit-exact.
        const auto r = std::to_chars(buf, buf + sizeof(buf), cols[k][i]);
        line.append(buf, r.ptr);
        line.push_back(k + 1 < nf ? ' ' : '\n');
      }
      f << line;
    }
  } else {
    std::vector<float> row(static_cast<std::size_t>(nf));
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      for (int k = 0; k < nf; ++k) row[static_cast<std::size_t>(k)] = cols[k][i];
      f.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(float)));
    }
  }
  f.flush();
  if (!f) throw IoError(path, ": write failed");
}

}  // namespace tongs::io_detail
