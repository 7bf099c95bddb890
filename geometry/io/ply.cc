// PLY reader and writer (own parser: PCL's PLY reader prints and tolerates too much to be the
// place where malformed input is turned into errors). Supports ascii, binary_little_endian and
// binary_big_endian, any scalar property types, list properties (skipped), elements before and
// after "vertex". Every read is bounds-checked against the file length.
#include <bit>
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

namespace tongs::io_detail {
namespace {

enum class PlyType : uint8_t { kNone, kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };

PlyType ParseType(const std::string& s) {
  if (s == "char" || s == "int8") return PlyType::kI8;
  if (s == "uchar" || s == "uint8") return PlyType::kU8;
  if (s == "short" || s == "int16") return PlyType::kI16;
  if (s == "ushort" || s == "uint16") return PlyType::kU16;
  if (s == "int" || s == "int32") return PlyType::kI32;
  if (s == "uint" || s == "uint32") return PlyType::kU32;
  if (s == "float" || s == "float32") return PlyType::kF32;
  if (s == "double" || s == "float64") return PlyType::kF64;
  return PlyType::kNone;
}

std::size_t TypeSize(PlyType t) {
  switch (t) {
    case PlyType::kI8: case PlyType::kU8: return 1;
    case PlyType::kI16: case PlyType::kU16: return 2;
    case PlyType::kI32: case PlyType::kU32: case PlyType::kF32: return 4;
    case PlyType::kF64: return 8;
    case PlyType::kNone: break;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kNone;       ///< scalar type, or the item type of a list
  PlyType list_count = PlyType::kNone;  ///< kNone for a scalar property
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
};

enum class PlyFormat { kAscii, kLittle, kBig };

// Reads one binary scalar as double (host is little-endian: static_assert below).
static_assert(std::endian::native == std::endian::little, "PLY reader assumes a little-endian host");
double LoadBinary(const char* p, PlyType t, bool swap) {
  unsigned char b[8];
  const std::size_t n = TypeSize(t);
  std::memcpy(b, p, n);
  if (swap)
    for (std::size_t k = 0; k < n / 2; ++k) std::swap(b[k], b[n - 1 - k]);
  switch (t) {
    case PlyType::kI8: { int8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::kU8: { uint8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::kI16: { int16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::kU16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::kI32: { int32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kU32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kF32: { float v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kF64: { double v; std::memcpy(&v, b, 8); return v; }
    case PlyType::kNone: break;
  }
  return 0.0;
}

// Sequential reader over the body with bounds checks; throws IoError naming the file.
class BodyReader {
 public:
  BodyReader(const std::string& path, const std::string& bytes, std::size_t pos, PlyFormat f)
      : path_(path), bytes_(bytes), pos_(pos), format_(f) {}

  double Next(PlyType t) {
    if (format_ == PlyFormat::kAscii) return NextAscii();
    const std::size_t n = TypeSize(t);
    if (pos_ + n > bytes_.size()) throw IoError(path_, ": truncated PLY body at byte ", pos_);
    const double v = LoadBinary(bytes_.data() + pos_, t, format_ == PlyFormat::kBig);
    pos_ += n;
    return v;
  }
  void Skip(PlyType t, uint64_t count) {
    if (format_ == PlyFormat::kAscii) {
      for (uint64_t k = 0; k < count; ++k) NextAscii();
      return;
    }
    const uint64_t n = TypeSize(t) * count;
    if (n > bytes_.size() - pos_) throw IoError(path_, ": truncated PLY body at byte ", pos_);
    pos_ += static_cast<std::size_t>(n);
  }
  std::size_t remaining() const { return bytes_.size() - pos_; }

 private:
  double NextAscii() {
    while (pos_ < bytes_.size() && std::isspace(static_cast<unsigned char>(bytes_[pos_]))) ++pos_;
    if (pos_ >= bytes_.size()) throw IoError(path_, ": truncated PLY ascii body");
    const char* b = bytes_.data() + pos_;
    const char* e = bytes_.data() + bytes_.size();
    const char* t = b;
    while (t < e && !std::isspace(static_cast<unsigned char>(*t))) ++t;
    double v = 0.0;
    const char* start = (*b == '+') ? b + 1 : b;
    const auto r = std::from_chars(start, t, v);
    if (r.ec != std::errc() || r.ptr != t) {
      // from_chars does not accept "nan"/"inf" spellings with case variants used by some writers.
      const std::string tok(b, static_cast<std::size_t>(std::min<std::ptrdiff_t>(t - b, 32)));
      if (tok == "nan" || tok == "NaN" || tok == "-nan") v = std::numeric_limits<double>::quiet_NaN();
      else throw IoError(path_, ": bad number '", tok, "' in PLY ascii body");
    }
    pos_ = static_cast<std::size_t>(t - bytes_.data());
    return v;
  }

  const std::string& path_;
  const std::string& bytes_;
  std::size_t pos_;
  PlyFormat format_;
};

}  // namespace

Cloud ReadPly(const std::string& path, const ReadOptions& options, ReadInfo* info) {
  const std::string bytes = ReadFileBytes(path);
  auto fail = [&](const std::string& why) -> Error { return IoError(path, ": invalid PLY header: ", why); };
  if (bytes.compare(0, 3, "ply") != 0) throw fail("missing 'ply' magic");
  // Header lines up to end_header.
  std::size_t pos = 0;
  PlyFormat format = PlyFormat::kAscii;
  bool have_format = false;
  std::vector<PlyElement> elems;
  Vec3f viewpoint = Vec3f::Zero();
  bool first = true;
  for (;;) {
    if (pos >= bytes.size()) throw fail("no end_header (truncated or not a PLY file)");
    if (pos > (1u << 16)) throw fail("header longer than 64 KiB");
    std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) throw fail("no end_header (truncated)");
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (first) {
      if (line != "ply") throw fail("first line must be 'ply'");
      first = false;
      continue;
    }
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key.empty()) continue;
    if (key == "end_header") break;
    if (key == "comment" || key == "obj_info") {
      std::string word;
      ls >> word;
      if (word == "viewpoint") {
        float v[3];
        if (!(ls >> v[0] >> v[1] >> v[2]) || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
          throw fail("bad viewpoint comment");
        viewpoint = Vec3f(v[0], v[1], v[2]);
      }
      continue;
    }
    if (key == "format") {
      std::string f, ver;
      ls >> f >> ver;
      if (f == "ascii") format = PlyFormat::kAscii;
      else if (f == "binary_little_endian") format = PlyFormat::kLittle;
      else if (f == "binary_big_endian") format = PlyFormat::kBig;
      else throw fail("unknown format '" + f.substr(0, 32) + "'");
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      std::string count;
      ls >> e.name >> count;
      char* end = nullptr;
      const unsigned long long c = std::strtoull(count.c_str(), &end, 10);
      if (e.name.empty() || count.empty() || *end != '\0' || count[0] == '-') throw fail("bad element line");
      e.count = c;
      elems.push_back(e);
    } else if (key == "property") {
      if (elems.empty()) throw fail("property before any element");
      PlyProperty p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, it;
        ls >> ct >> it >> p.name;
        p.list_count = ParseType(ct);
        p.type = ParseType(it);
        if (p.list_count == PlyType::kNone || p.list_count == PlyType::kF32 || p.list_count == PlyType::kF64 ||
            p.type == PlyType::kNone)
          throw fail("bad list property");
      } else {
        p.type = ParseType(t);
        ls >> p.name;
        if (p.type == PlyType::kNone || p.name.empty()) throw fail("bad property '" + t.substr(0, 32) + "'");
      }
      elems.back().props.push_back(p);
    } else {
      throw fail("unknown keyword '" + key.substr(0, 32) + "'");
    }
  }
  if (!have_format) throw fail("no format line");
  int vertex = -1;
  for (std::size_t k = 0; k < elems.size(); ++k)
    if (elems[k].name == "vertex") vertex = static_cast<int>(k);
  if (vertex < 0) throw fail("no vertex element");
  const PlyElement& ve = elems[static_cast<std::size_t>(vertex)];
  int ix[6] = {-1, -1, -1, -1, -1, -1};
  const char* names[6][2] = {{"x", "x"}, {"y", "y"}, {"z", "z"}, {"nx", "normal_x"}, {"ny", "normal_y"}, {"nz", "normal_z"}};
  bool vertex_lists = false;
  for (std::size_t p = 0; p < ve.props.size(); ++p) {
    if (ve.props[p].list_count != PlyType::kNone) vertex_lists = true;
    for (int a = 0; a < 6; ++a)
      if (ve.props[p].list_count == PlyType::kNone && (ve.props[p].name == names[a][0] || ve.props[p].name == names[a][1]))
        ix[a] = static_cast<int>(p);
  }
  if (ix[0] < 0 || ix[1] < 0 || ix[2] < 0) throw fail("vertex needs x, y, z scalar properties");
  if (ve.count >= std::numeric_limits<uint32_t>::max()) throw fail("too many vertices");
  // Size check before allocating: binary scalar vertices have a fixed stride; an ascii value
  // needs at least two bytes.
  const std::size_t body = bytes.size() - pos;
  if (!vertex_lists) {
    std::size_t stride = 0;
    for (const auto& p : ve.props) stride += format == PlyFormat::kAscii ? 2 : TypeSize(p.type);
    if (ve.count * stride > body + (format == PlyFormat::kAscii ? 1 : 0))
      throw IoError(path, ": truncated PLY: ", ve.count, " vertices need ", ve.count * stride, " bytes, file has ", body);
  } else if (ve.count > body) {
    throw IoError(path, ": truncated PLY: ", ve.count, " vertices in ", body, " bytes");
  }

  BodyReader rd(path, bytes, pos, format);
  auto skip_element = [&](const PlyElement& e) {
    for (uint64_t r = 0; r < e.count; ++r)
      for (const auto& p : e.props) {
        if (p.list_count == PlyType::kNone) {
          rd.Skip(p.type, 1);
        } else {
          const double c = rd.Next(p.list_count);
          if (!(c >= 0) || c > 1e9) throw IoError(path, ": corrupt PLY list length ", c);
          rd.Skip(p.type, static_cast<uint64_t>(c));
        }
      }
  };
  for (int k = 0; k < vertex; ++k) skip_element(elems[static_cast<std::size_t>(k)]);

  const std::size_t n = static_cast<std::size_t>(ve.count);
  const bool file_normals = ix[3] >= 0 && ix[4] >= 0 && ix[5] >= 0;
  const bool with_normals = options.read_normals && file_normals;
  std::vector<float> vals(n * 6, 0.0f);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t p = 0; p < ve.props.size(); ++p) {
      const PlyProperty& pr = ve.props[p];
      if (pr.list_count != PlyType::kNone) {
        const double c = rd.Next(pr.list_count);
        if (!(c >= 0) || c > 1e9) throw IoError(path, ": corrupt PLY list length ", c);
        rd.Skip(pr.type, static_cast<uint64_t>(c));
        continue;
      }
      const double v = rd.Next(pr.type);
      for (int a = 0; a < 6; ++a)
        if (ix[a] == static_cast<int>(p)) vals[i * 6 + static_cast<std::size_t>(a)] = static_cast<float>(v);
    }
  }
  Cloud c = BuildCloud(n, with_normals, viewpoint, options.T_base_file, info, [&](std::size_t i, float* p, float* q) {
    for (int a = 0; a < 3; ++a) p[a] = vals[i * 6 + static_cast<std::size_t>(a)];
    for (int a = 0; a < 3; ++a) q[a] = vals[i * 6 + 3 + static_cast<std::size_t>(a)];
  });
  if (info) {
    info->format = CloudFormat::kPly;
    info->width = static_cast<int>(n);
    info->height = 1;
    info->had_normals = file_normals;
    info->encoding = format == PlyFormat::kAscii ? "ascii" : (format == PlyFormat::kLittle ? "binary_little_endian" : "binary_big_endian");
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
