#include "sim/mesh_io.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <unordered_map>
#include <vector>

#include "geometry/error.h"

namespace tongs {
namespace {

[[noreturn]] void Fail(const std::string& name, const std::string& what) {
  throw IoError("mesh file ", name, ": ", what);
}

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

// Whitespace tokenizer over a line or a whole buffer.
struct Tokens {
  std::string_view s;
  std::size_t pos = 0;
  std::string_view Next() {
    while (pos < s.size() && IsSpace(s[pos])) ++pos;
    const std::size_t b = pos;
    while (pos < s.size() && !IsSpace(s[pos])) ++pos;
    return s.substr(b, pos - b);
  }
};

bool ParseDouble(std::string_view t, double* v) {
  if (t.empty()) return false;
  if (t.front() == '+') t.remove_prefix(1);
  const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size() && std::isfinite(*v);
}

bool ParseInt(std::string_view t, long long* v) {
  if (t.empty()) return false;
  if (t.front() == '+') t.remove_prefix(1);
  const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

// Adds a polygon as a triangle fan, dropping triangles with a repeated index.
void AddPolygon(TriangleMesh& m, const std::vector<uint32_t>& poly) {
  for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
    const uint32_t a = poly[0], b = poly[k], c = poly[k + 1];
    if (a == b || b == c || a == c) continue;
    m.triangles.push_back({a, b, c});
  }
}

TriangleMesh ParseObj(std::string_view s, const std::string& name) {
  TriangleMesh m;
  std::vector<uint32_t> poly;
  std::size_t line_no = 0, pos = 0;
  while (pos < s.size()) {
    std::size_t e = s.find('\n', pos);
    if (e == std::string_view::npos) e = s.size();
    const std::string_view line = s.substr(pos, e - pos);
    pos = e + 1;
    ++line_no;
    Tokens tk{line};
    const std::string_view key = tk.Next();
    if (key == "v") {
      double x, y, z;
      if (!ParseDouble(tk.Next(), &x) || !ParseDouble(tk.Next(), &y) || !ParseDouble(tk.Next(), &z))
        Fail(name, "line " + std::to_string(line_no) + ": bad vertex");
      m.vertices.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    } else if (key == "f") {
      poly.clear();
      for (std::string_view t = tk.Next(); !t.empty(); t = tk.Next()) {
        long long i;
        const std::string_view first = t.substr(0, t.find('/'));  // v, v/vt, v//vn, v/vt/vn
        if (!ParseInt(first, &i) || i == 0)
          Fail(name, "line " + std::to_string(line_no) + ": bad face index '" + std::string(t) + "'");
        const long long nv = static_cast<long long>(m.vertices.size());
        const long long idx = i > 0 ? i - 1 : nv + i;  // negative: relative to the end
        if (idx < 0 || idx >= nv)
          Fail(name, "line " + std::to_string(line_no) + ": face index " + std::to_string(i) + " out of range (" +
                         std::to_string(nv) + " vertices so far)");
        poly.push_back(static_cast<uint32_t>(idx));
      }
      if (poly.size() < 3) Fail(name, "line " + std::to_string(line_no) + ": face with fewer than 3 vertices");
      AddPolygon(m, poly);
    }
  }
  return m;
}

struct Vec3fHash {
  std::size_t operator()(const std::array<uint32_t, 3>& k) const noexcept {
    uint64_t h = k[0];
    h = h * 0x9E3779B97F4A7C15ull ^ k[1];
    h = h * 0x9E3779B97F4A7C15ull ^ k[2];
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

// STL stores every triangle's corners; welding identical coordinates restores the shared
// vertices (3x less memory, and a closed mesh for the physics engine's hull).
class Welder {
 public:
  explicit Welder(TriangleMesh& m) : m_(m) {}
  uint32_t Add(const Vec3f& p) {
    std::array<uint32_t, 3> key;
    for (int k = 0; k < 3; ++k) {
      const float f = p[k] == 0.0f ? 0.0f : p[k];  // -0 and +0 weld
      key[static_cast<std::size_t>(k)] = std::bit_cast<uint32_t>(f);
    }
    auto [it, inserted] = map_.try_emplace(key, static_cast<uint32_t>(m_.vertices.size()));
    if (inserted) m_.vertices.push_back(p);
    return it->second;
  }

 private:
  TriangleMesh& m_;
  std::unordered_map<std::array<uint32_t, 3>, uint32_t, Vec3fHash> map_;
};

TriangleMesh ParseStlBinary(std::string_view s, uint32_t n, const std::string& name) {
  TriangleMesh m;
  m.triangles.reserve(n);
  Welder w(m);
  std::vector<uint32_t> poly(3);
  for (uint32_t t = 0; t < n; ++t) {
    const char* rec = s.data() + 84 + 50 * static_cast<std::size_t>(t);
    for (int k = 0; k < 3; ++k) {
      float xyz[3];
      std::memcpy(xyz, rec + 12 + 12 * k, 12);  // little-endian float32 (every supported host)
      if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2]))
        Fail(name, "triangle " + std::to_string(t) + " has a non-finite vertex");
      poly[static_cast<std::size_t>(k)] = w.Add(Vec3f(xyz[0], xyz[1], xyz[2]));
    }
    AddPolygon(m, poly);
  }
  return m;
}

TriangleMesh ParseStlAscii(std::string_view s, const std::string& name) {
  TriangleMesh m;
  Welder w(m);
  Tokens tk{s};
  std::vector<uint32_t> poly;
  std::size_t corners = 0;
  for (std::string_view t = tk.Next(); !t.empty(); t = tk.Next()) {
    if (t == "vertex") {
      double x, y, z;
      if (!ParseDouble(tk.Next(), &x) || !ParseDouble(tk.Next(), &y) || !ParseDouble(tk.Next(), &z))
        Fail(name, "bad ASCII STL vertex " + std::to_string(corners));
      poly.push_back(w.Add(Vec3f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z))));
      ++corners;
    } else if (t == "endloop") {
      if (poly.size() < 3) Fail(name, "ASCII STL facet with " + std::to_string(poly.size()) + " vertices");
      AddPolygon(m, poly);
      poly.clear();
    }
  }
  if (!poly.empty()) Fail(name, "truncated ASCII STL (facet without endloop)");
  return m;
}

TriangleMesh ParseStl(std::string_view s, const std::string& name) {
  if (s.size() >= 84) {
    uint32_t n;
    std::memcpy(&n, s.data() + 80, 4);
    const uint64_t need = 84 + 50 * static_cast<uint64_t>(n);
    if (need == s.size()) return ParseStlBinary(s, n, name);
  }
  std::size_t b = 0;
  while (b < s.size() && IsSpace(s[b])) ++b;
  if (s.substr(b, 5) == "solid" && s.find("facet", b) != std::string_view::npos) return ParseStlAscii(s, name);
  if (s.size() >= 84) {
    uint32_t n;
    std::memcpy(&n, s.data() + 80, 4);
    const uint64_t need = 84 + 50 * static_cast<uint64_t>(n);
    if (need < s.size()) return ParseStlBinary(s, n, name);  // trailing bytes after the records
    Fail(name, "truncated binary STL: header says " + std::to_string(n) + " triangles (" + std::to_string(need) +
                   " bytes), file has " + std::to_string(s.size()));
  }
  Fail(name, "not an STL file (" + std::to_string(s.size()) + " bytes, no 'solid ... facet' and too short for binary)");
}

// ---- PLY -----------------------------------------------------------------------------------

enum class PlyType { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };

bool PlyTypeOf(std::string_view t, PlyType* out) {
  static const std::pair<std::string_view, PlyType> kTable[] = {
      {"char", PlyType::kI8},    {"int8", PlyType::kI8},     {"uchar", PlyType::kU8},   {"uint8", PlyType::kU8},
      {"short", PlyType::kI16},  {"int16", PlyType::kI16},   {"ushort", PlyType::kU16}, {"uint16", PlyType::kU16},
      {"int", PlyType::kI32},    {"int32", PlyType::kI32},   {"uint", PlyType::kU32},   {"uint32", PlyType::kU32},
      {"float", PlyType::kF32},  {"float32", PlyType::kF32}, {"double", PlyType::kF64}, {"float64", PlyType::kF64}};
  for (const auto& [n, v] : kTable)
    if (n == t) { *out = v; return true; }
  return false;
}

std::size_t PlySize(PlyType t) {
  switch (t) {
    case PlyType::kI8: case PlyType::kU8: return 1;
    case PlyType::kI16: case PlyType::kU16: return 2;
    case PlyType::kI32: case PlyType::kU32: case PlyType::kF32: return 4;
    case PlyType::kF64: return 8;
  }
  return 1;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kF32;
  bool is_list = false;
  PlyType count_type = PlyType::kU8;
};
struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
};

// Sequential reader of PLY values (ASCII tokens or binary of either endianness).
class PlyBody {
 public:
  PlyBody(std::string_view s, int format, const std::string& name) : s_(s), tk_{s}, format_(format), name_(name) {}
  double Read(PlyType t) {
    if (format_ == 0) {
      double v;
      const std::string_view tok = tk_.Next();
      if (tok.empty()) Fail(name_, "truncated ASCII PLY body");
      if (!ParseDouble(tok, &v)) Fail(name_, "bad ASCII PLY value '" + std::string(tok.substr(0, 32)) + "'");
      return v;
    }
    const std::size_t n = PlySize(t);
    if (pos_ + n > s_.size()) Fail(name_, "truncated binary PLY body");
    unsigned char b[8];
    std::memcpy(b, s_.data() + pos_, n);
    pos_ += n;
    const bool file_big = format_ == 2;
    if (file_big != (std::endian::native == std::endian::big)) std::reverse(b, b + n);
    switch (t) {
      case PlyType::kI8: { int8_t v; std::memcpy(&v, b, 1); return v; }
      case PlyType::kU8: return b[0];
      case PlyType::kI16: { int16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::kU16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::kI32: { int32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kU32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kF32: { float v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kF64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
  }
  std::size_t remaining() const { return format_ == 0 ? s_.size() - std::min(s_.size(), tk_.pos) : s_.size() - pos_; }
  bool ascii() const { return format_ == 0; }

 private:
  std::string_view s_;
  Tokens tk_;
  std::size_t pos_ = 0;
  int format_;  // 0 ascii, 1 binary_little_endian, 2 binary_big_endian
  const std::string& name_;
};

TriangleMesh ParsePly(std::string_view s, const std::string& name) {
  if (s.substr(0, 3) != "ply") Fail(name, "not a PLY file (no 'ply' magic)");
  const std::size_t end = s.find("end_header");
  if (end == std::string_view::npos) Fail(name, "PLY header without end_header");
  std::size_t body = s.find('\n', end);
  if (body == std::string_view::npos) Fail(name, "PLY header not terminated by a newline");
  ++body;
  int format = -1;
  std::vector<PlyElement> elems;
  std::size_t pos = 0;
  while (pos < end) {
    std::size_t e = s.find('\n', pos);
    if (e == std::string_view::npos || e > end) e = end;
    Tokens tk{s.substr(pos, e - pos)};
    pos = e + 1;
    const std::string_view key = tk.Next();
    if (key == "format") {
      const std::string_view f = tk.Next();
      format = f == "ascii" ? 0 : f == "binary_little_endian" ? 1 : f == "binary_big_endian" ? 2 : -1;
      if (format < 0) Fail(name, "unknown PLY format '" + std::string(f) + "'");
    } else if (key == "element") {
      PlyElement el;
      el.name = std::string(tk.Next());
      long long n;
      if (!ParseInt(tk.Next(), &n) || n < 0) Fail(name, "bad PLY element count for '" + el.name + "'");
      el.count = static_cast<uint64_t>(n);
      elems.push_back(std::move(el));
    } else if (key == "property") {
      if (elems.empty()) Fail(name, "PLY property before any element");
      PlyProperty p;
      std::string_view t = tk.Next();
      if (t == "list") {
        p.is_list = true;
        if (!PlyTypeOf(tk.Next(), &p.count_type)) Fail(name, "bad PLY list count type");
        t = tk.Next();
      }
      if (!PlyTypeOf(t, &p.type)) Fail(name, "unknown PLY property type '" + std::string(t) + "'");
      p.name = std::string(tk.Next());
      elems.back().props.push_back(std::move(p));
    }
  }
  if (format < 0) Fail(name, "PLY header has no format line");
  PlyBody rd(s.substr(body), format, name);
  TriangleMesh m;
  std::vector<uint32_t> poly;
  uint64_t n_vertices = 0;
  bool have_vertices = false;
  for (const PlyElement& el : elems) {
    // Every value takes at least 1 byte (binary) or 2 (ASCII digit + separator): reject counts
    // the remaining bytes cannot hold before reserving anything.
    std::size_t min_bytes = 0;
    for (const auto& p : el.props) min_bytes += p.is_list ? PlySize(p.count_type) : PlySize(p.type);
    if (rd.ascii()) min_bytes = 2 * el.props.size();
    if (min_bytes > 0 && el.count > rd.remaining() / min_bytes)
      Fail(name, "truncated PLY: element '" + el.name + "' declares " + std::to_string(el.count) + " entries");
    const bool is_vertex = el.name == "vertex", is_face = el.name == "face";
    int ix = -1, iy = -1, iz = -1, iface = -1;
    for (std::size_t k = 0; k < el.props.size(); ++k) {
      const auto& p = el.props[k];
      if (!p.is_list && p.name == "x") ix = static_cast<int>(k);
      if (!p.is_list && p.name == "y") iy = static_cast<int>(k);
      if (!p.is_list && p.name == "z") iz = static_cast<int>(k);
      if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) iface = static_cast<int>(k);
    }
    if (is_vertex) {
      if (ix < 0 || iy < 0 || iz < 0) Fail(name, "PLY vertex element lacks x, y or z");
      m.vertices.reserve(el.count);
      n_vertices = el.count;
      have_vertices = true;
    }
    if (is_face) {
      if (iface < 0) Fail(name, "PLY face element lacks vertex_indices");
      if (!have_vertices) Fail(name, "PLY face element before the vertex element");
    }
    for (uint64_t r = 0; r < el.count; ++r) {
      double xyz[3] = {0, 0, 0};
      for (std::size_t k = 0; k < el.props.size(); ++k) {
        const auto& p = el.props[k];
        if (p.is_list) {
          const double cnt = rd.Read(p.count_type);
          if (!(cnt >= 0 && cnt <= 1e6) || cnt != std::floor(cnt)) Fail(name, "bad PLY list length");
          const auto c = static_cast<std::size_t>(cnt);
          if (is_face && static_cast<int>(k) == iface) {
            poly.clear();
            for (std::size_t j = 0; j < c; ++j) {
              const double id = rd.Read(p.type);
              if (!(id >= 0 && id < static_cast<double>(n_vertices)) || id != std::floor(id))
                Fail(name, "PLY face " + std::to_string(r) + " has vertex index " + std::to_string(id) +
                               " out of range (" + std::to_string(n_vertices) + " vertices)");
              poly.push_back(static_cast<uint32_t>(id));
            }
            if (c < 3) Fail(name, "PLY face " + std::to_string(r) + " has fewer than 3 vertices");
            AddPolygon(m, poly);
          } else {
            for (std::size_t j = 0; j < c; ++j) rd.Read(p.type);
          }
        } else {
          const double v = rd.Read(p.type);
          if (static_cast<int>(k) == ix) xyz[0] = v;
          if (static_cast<int>(k) == iy) xyz[1] = v;
          if (static_cast<int>(k) == iz) xyz[2] = v;
        }
      }
      if (is_vertex) {
        if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2]))
          Fail(name, "PLY vertex " + std::to_string(r) + " is not finite");
        m.vertices.emplace_back(static_cast<float>(xyz[0]), static_cast<float>(xyz[1]), static_cast<float>(xyz[2]));
      }
    }
  }
  return m;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

TriangleMesh ParseMesh(std::string_view bytes, MeshFormat format, const std::string& name) {
  TONGS_CHECK(format != MeshFormat::kAuto, "ParseMesh needs an explicit format for ", name);
  if (bytes.empty()) Fail(name, "empty file");
  TriangleMesh m = format == MeshFormat::kObj ? ParseObj(bytes, name)
                   : format == MeshFormat::kStl ? ParseStl(bytes, name)
                                                : ParsePly(bytes, name);
  if (m.triangles.empty()) Fail(name, "no triangles");
  return m;
}

TriangleMesh LoadMesh(const std::string& path, double scale, MeshFormat format) {
  TONGS_CHECK(std::isfinite(scale) && scale > 0, "mesh scale must be finite and > 0, got ", scale, " for ", path);
  if (format == MeshFormat::kAuto) {
    const std::size_t dot = path.find_last_of('.');
    const std::string ext = dot == std::string::npos ? "" : Lower(path.substr(dot + 1));
    if (ext == "obj") format = MeshFormat::kObj;
    else if (ext == "stl") format = MeshFormat::kStl;
    else if (ext == "ply") format = MeshFormat::kPly;
    else throw InvalidInput("mesh file ", path, ": unknown extension '", ext, "' (expected .obj, .stl or .ply)");
  }
  std::ifstream f(path, std::ios::binary);
  if (!f) Fail(path, "cannot open");
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) Fail(path, "read error");
  TriangleMesh m = ParseMesh(ss.str(), format, path);
  if (scale != 1.0) ScaleInPlace(m, scale);
  return m;
}

std::string EncodeBinaryStl(const TriangleMesh& m) {
  std::string out(84 + 50 * m.triangles.size(), '\0');
  const std::string head = "tongs binary STL";
  std::memcpy(out.data(), head.data(), head.size());
  const auto n = static_cast<uint32_t>(m.triangles.size());
  std::memcpy(out.data() + 80, &n, 4);
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    char* rec = out.data() + 84 + 50 * t;
    const Vec3f a = m.vertices[m.triangles[t][0]], b = m.vertices[m.triangles[t][1]], c = m.vertices[m.triangles[t][2]];
    Vec3f nrm = (b - a).cross(c - a);
    if (nrm.norm() > 0) nrm.normalize();
    const Vec3f* vs[4] = {&nrm, &a, &b, &c};
    for (int k = 0; k < 4; ++k) std::memcpy(rec + 12 * k, vs[k]->data(), 12);
  }
  return out;
}

}  // namespace tongs
