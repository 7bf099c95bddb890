// PCD through PCL io: the only translation unit that includes PCL (toolchain.md: pcd_io.h costs
// ~4.4 s per TU). The header is validated here first, against the file length, because PCL's
// own reader trusts it: a truncated binary body would be read past the end (PCL mmaps the file;
// we hand it an in-memory copy whose size we have checked), and a huge POINTS count in a tiny
// file would make it allocate gigabytes.
#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>

#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "geometry/io/io_internal.h"

namespace tongs::io_detail {
namespace {

struct PcdHeader {
  std::vector<std::string> fields;
  std::vector<int> size, count;
  std::vector<char> type;
  uint64_t width = 0, height = 1, points = 0;
  bool has_width = false, has_points = false, has_viewpoint = false;
  double viewpoint[7] = {0, 0, 0, 1, 0, 0, 0};
  std::string data;            ///< ascii | binary | binary_compressed
  std::size_t data_idx = 0;    ///< byte offset of the body
  std::size_t point_step = 0;  ///< bytes per point (binary)
  std::size_t values_per_point = 0;
};

constexpr std::size_t kMaxHeaderBytes = 1 << 16;
constexpr std::size_t kMaxPointStep = 1 << 16;

bool ParseUnsigned(const std::string& s, uint64_t& v) {
  if (s.empty() || s.size() > 18) return false;
  v = 0;
  for (char ch : s) {
    if (ch < '0' || ch > '9') return false;
    v = v * 10 + static_cast<uint64_t>(ch - '0');
  }
  return true;
}

// Strict header parse; throws IoError naming the file and the first problem.
PcdHeader ParseHeader(const std::string& path, const std::string& bytes) {
  PcdHeader h;
  std::size_t pos = 0;
  auto fail = [&](const std::string& why) -> Error { return IoError(path, ": invalid PCD header: ", why); };
  bool have_size = false, have_type = false, have_count = false;
  while (true) {
    if (pos >= bytes.size()) throw fail("no DATA line (truncated or not a PCD file)");
    if (pos > kMaxHeaderBytes) throw fail("header longer than 64 KiB");
    std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) eol = bytes.size();
    std::string line = bytes.substr(pos, eol - pos);
    pos = std::min(bytes.size(), eol + 1);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    for (char ch : line)
      if (static_cast<unsigned char>(ch) < 0x20 && ch != '\t') throw fail("binary bytes in header");
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::vector<std::string> tok;
    for (std::string t; ls >> t;) tok.push_back(t);
    if (key == "VERSION") continue;
    if (key == "FIELDS" || key == "COLUMNS") {
      if (tok.empty()) throw fail("FIELDS is empty");
      h.fields = tok;
    } else if (key == "SIZE") {
      have_size = true;
      for (const auto& t : tok) {
        uint64_t v;
        if (!ParseUnsigned(t, v) || (v != 1 && v != 2 && v != 4 && v != 8)) throw fail("bad SIZE '" + t + "'");
        h.size.push_back(static_cast<int>(v));
      }
    } else if (key == "TYPE") {
      have_type = true;
      for (const auto& t : tok) {
        if (t.size() != 1 || (t[0] != 'F' && t[0] != 'I' && t[0] != 'U')) throw fail("bad TYPE '" + t + "'");
        h.type.push_back(t[0]);
      }
    } else if (key == "COUNT") {
      have_count = true;
      for (const auto& t : tok) {
        uint64_t v;
        if (!ParseUnsigned(t, v) || v == 0 || v > kMaxPointStep) throw fail("bad COUNT '" + t + "'");
        h.count.push_back(static_cast<int>(v));
      }
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      uint64_t v;
      if (tok.size() != 1 || !ParseUnsigned(tok[0], v)) throw fail("bad " + key + " value");
      if (key == "WIDTH") { h.width = v; h.has_width = true; }
      if (key == "HEIGHT") h.height = v;
      if (key == "POINTS") { h.points = v; h.has_points = true; }
    } else if (key == "VIEWPOINT") {
      if (tok.size() != 7) throw fail("VIEWPOINT needs 7 values");
      for (int k = 0; k < 7; ++k) {
        char* end = nullptr;
        h.viewpoint[k] = std::strtod(tok[static_cast<std::size_t>(k)].c_str(), &end);
        // Finite as a float too: the viewpoint is stored as Vec3f, and 1e300 would become inf
        // (found by fuzz/, target pcd).
        if (end == tok[static_cast<std::size_t>(k)].c_str() || *end != '\0' || !std::isfinite(h.viewpoint[k]) ||
            !std::isfinite(static_cast<float>(h.viewpoint[k])))
          throw fail("bad VIEWPOINT value '" + tok[static_cast<std::size_t>(k)] + "'");
      }
      h.has_viewpoint = true;
    } else if (key == "DATA") {
      if (tok.size() != 1 || (tok[0] != "ascii" && tok[0] != "binary" && tok[0] != "binary_compressed"))
        throw fail("DATA must be ascii, binary or binary_compressed");
      h.data = tok[0];
      h.data_idx = pos;
      break;
    } else {
      throw fail("unknown keyword '" + key.substr(0, 32) + "'");
    }
  }
  const std::size_t nf = h.fields.size();
  if (nf == 0) throw fail("no FIELDS");
  if (!have_size || h.size.size() != nf) throw fail("SIZE count does not match FIELDS");
  if (!have_type || h.type.size() != nf) throw fail("TYPE count does not match FIELDS");
  if (!have_count) h.count.assign(nf, 1);
  if (h.count.size() != nf) throw fail("COUNT count does not match FIELDS");
  if (!h.has_width) throw fail("no WIDTH");
  if (!h.has_points) h.points = h.width * h.height;
  if (h.width > 0xffffffffull || h.height > 0xffffffffull || h.width * h.height != h.points)
    throw fail("WIDTH*HEIGHT != POINTS");
  if (h.points >= std::numeric_limits<uint32_t>::max()) throw fail("too many points");
  bool fx = false, fy = false, fz = false;
  for (std::size_t f = 0; f < nf; ++f) {
    if (h.type[f] == 'F' && h.size[f] != 4 && h.size[f] != 8) throw fail("float field with SIZE not 4 or 8");
    h.point_step += static_cast<std::size_t>(h.size[f]) * static_cast<std::size_t>(h.count[f]);
    h.values_per_point += static_cast<std::size_t>(h.count[f]);
    if (h.point_step > kMaxPointStep) throw fail("point size over 64 KiB");
    const bool coord = h.fields[f] == "x" || h.fields[f] == "y" || h.fields[f] == "z";
    if (coord && (h.type[f] != 'F' || h.count[f] != 1)) throw fail("field " + h.fields[f] + " must be a float scalar");
    fx |= h.fields[f] == "x"; fy |= h.fields[f] == "y"; fz |= h.fields[f] == "z";
  }
  if (!(fx && fy && fz)) throw fail("fields x, y, z are required");

  // Body size against the file length.
  const std::size_t body = bytes.size() - h.data_idx;
  if (h.data == "ascii") {
    // Each value needs at least one character and one separator.
    if (h.points > 0 && h.points * h.values_per_point * 2 > body + 1)
      throw IoError(path, ": truncated PCD: ", h.points, " points need more than the ", body, " body bytes");
  } else if (h.data == "binary") {
    if (h.points * h.point_step > body)
      throw IoError(path, ": truncated PCD: binary body needs ", h.points * h.point_step, " bytes, file has ", body);
  } else {
    if (body < 8) throw IoError(path, ": truncated PCD: missing binary_compressed sizes");
    uint32_t comp = 0, raw = 0;
    std::memcpy(&comp, bytes.data() + h.data_idx, 4);
    std::memcpy(&raw, bytes.data() + h.data_idx + 4, 4);
    if (static_cast<uint64_t>(comp) + 8 > body)
      throw IoError(path, ": truncated PCD: compressed body needs ", comp, " bytes, file has ", body - 8);
    if (static_cast<uint64_t>(raw) != h.points * h.point_step)
      throw IoError(path, ": corrupt PCD: uncompressed size ", raw, " != POINTS*point size ", h.points * h.point_step);
    if (h.points > 0 && comp == 0) throw IoError(path, ": corrupt PCD: empty compressed body");
  }
  return h;
}

// Silences PCL's console for the scope (its errors become our exceptions).
struct QuietPcl {
  QuietPcl() : saved(pcl::console::getVerbosityLevel()) { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); }
  ~QuietPcl() { pcl::console::setVerbosityLevel(saved); }
  pcl::console::VERBOSITY_LEVEL saved;
};

int FindField(const pcl::PCLPointCloud2& blob, const char* name) {
  for (std::size_t f = 0; f < blob.fields.size(); ++f)
    if (blob.fields[f].name == name) return static_cast<int>(f);
  return -1;
}

}  // namespace

Cloud ReadPcd(const std::string& path, const ReadOptions& options, ReadInfo* info) {
  const std::string bytes = ReadFileBytes(path);
  const PcdHeader h = ParseHeader(path, bytes);

  pcl::PCLPointCloud2 blob;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  {
    QuietPcl quiet;
    pcl::PCDReader reader;
    int version = 0, data_type = 0;
    unsigned int data_idx = 0;
    try {
      std::istringstream header_stream(bytes.substr(0, h.data_idx));
      if (reader.readHeader(header_stream, blob, origin, orientation, version, data_type, data_idx) < 0)
        throw IoError(path, ": PCL rejected the PCD header");
      if (data_idx != h.data_idx) throw IoError(path, ": PCL disagrees on the PCD header length");
      int rc = 0;
      if (data_type == 0) {
        std::istringstream body(bytes);
        body.seekg(static_cast<std::streamoff>(h.data_idx));
        rc = reader.readBodyASCII(body, blob, version);
      } else {
        rc = reader.readBodyBinary(reinterpret_cast<const unsigned char*>(bytes.data()), blob, version,
                                   data_type == 2, data_idx);
      }
      if (rc < 0) throw IoError(path, ": PCL could not parse the PCD ", h.data, " body (corrupt or truncated)");
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      throw IoError(path, ": PCL failed reading PCD: ", e.what());
    }
  }
  const std::size_t n = static_cast<std::size_t>(blob.width) * blob.height;
  if (n != h.points || blob.data.size() < n * blob.point_step)
    throw IoError(path, ": corrupt PCD: read ", blob.data.size(), " bytes for ", h.points, " points");

  const int fx = FindField(blob, "x"), fy = FindField(blob, "y"), fz = FindField(blob, "z");
  const int fnx = FindField(blob, "normal_x"), fny = FindField(blob, "normal_y"), fnz = FindField(blob, "normal_z");
  const int ids[6] = {fx, fy, fz, fnx, fny, fnz};
  // Field readers: float32 or float64 scalars, offsets checked against the point size.
  auto usable = [&](int f) {
    if (f < 0) return false;
    const auto& pf = blob.fields[static_cast<std::size_t>(f)];
    const std::size_t sz = pf.datatype == pcl::PCLPointField::FLOAT64 ? 8 : 4;
    return (pf.datatype == pcl::PCLPointField::FLOAT32 || pf.datatype == pcl::PCLPointField::FLOAT64) &&
           pf.offset + sz <= blob.point_step;
  };
  if (!usable(fx) || !usable(fy) || !usable(fz)) throw IoError(path, ": PCD x/y/z fields are not float scalars");
  const bool with_normals = options.read_normals && usable(fnx) && usable(fny) && usable(fnz);
  auto get = [&](int f, std::size_t i) -> float {
    const auto& pf = blob.fields[static_cast<std::size_t>(f)];
    const uint8_t* p = blob.data.data() + i * blob.point_step + pf.offset;
    if (pf.datatype == pcl::PCLPointField::FLOAT64) {
      double d;
      std::memcpy(&d, p, 8);
      return static_cast<float>(d);
    }
    float v;
    std::memcpy(&v, p, 4);
    return v;
  };
  const Vec3f viewpoint(static_cast<float>(h.viewpoint[0]), static_cast<float>(h.viewpoint[1]),
                        static_cast<float>(h.viewpoint[2]));
  Cloud c = BuildCloud(n, with_normals, viewpoint, options.T_base_file, info, [&](std::size_t i, float* p, float* q) {
    for (int a = 0; a < 3; ++a) p[a] = get(ids[a], i);
    if (with_normals)
      for (int a = 0; a < 3; ++a) q[a] = get(ids[3 + a], i);
  });
  if (info) {
    info->format = CloudFormat::kPcd;
    info->width = static_cast<int>(blob.width);
    info->height = static_cast<int>(blob.height);
    info->had_normals = usable(fnx) && usable(fny) && usable(fnz);
    info->encoding = h.data;
  }
  return c;
}

void WritePcd(const Cloud& cloud, const std::string& path, PcdEncoding encoding) {
  const bool normals = cloud.has_normals();
  pcl::PCLPointCloud2 blob;
  const char* names[7] = {"x", "y", "z", "normal_x", "normal_y", "normal_z", "curvature"};
  const int nf = normals ? 7 : 3;
  for (int f = 0; f < nf; ++f) {
    pcl::PCLPointField pf;
    pf.name = names[f];
    pf.offset = static_cast<pcl::uindex_t>(4 * f);
    pf.datatype = pcl::PCLPointField::FLOAT32;
    pf.count = 1;
    blob.fields.push_back(pf);
  }
  const std::size_t n = cloud.size();
  blob.width = static_cast<pcl::uindex_t>(n);
  blob.height = 1;
  blob.point_step = static_cast<pcl::uindex_t>(4 * nf);
  blob.row_step = blob.point_step * blob.width;
  blob.is_dense = true;
  blob.data.resize(n * blob.point_step);
  const float* cols[7] = {cloud.x.data(), cloud.y.data(), cloud.z.data(), cloud.nx.data(), cloud.ny.data(),
                          cloud.nz.data(), cloud.curvature.data()};
  for (std::size_t i = 0; i < n; ++i)
    for (int f = 0; f < nf; ++f) std::memcpy(blob.data.data() + i * blob.point_step + 4 * f, cols[f] + i, 4);
  const Vec3f vp = cloud.viewpoints.empty() ? Vec3f::Zero() : cloud.viewpoints[0];
  const Eigen::Vector4f origin(vp.x(), vp.y(), vp.z(), 0.0f);
  int rc = 0;
  {
    QuietPcl quiet;
    pcl::PCDWriter writer;
    try {
      if (encoding == PcdEncoding::kAscii) rc = writer.writeASCII(path, blob, origin, Eigen::Quaternionf::Identity(), 9);
      else if (encoding == PcdEncoding::kBinary) rc = writer.writeBinary(path, blob, origin, Eigen::Quaternionf::Identity());
      else rc = writer.writeBinaryCompressed(path, blob, origin, Eigen::Quaternionf::Identity());
    } catch (const std::exception& e) {
      throw IoError(path, ": cannot write PCD: ", e.what());
    }
  }
  if (rc < 0) throw IoError(path, ": cannot write PCD (PCL error ", rc, ")");
}

}  // namespace tongs::io_detail
