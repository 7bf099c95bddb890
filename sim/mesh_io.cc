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
#include "geometry/io/ply_format.h"
#include "geometry/io/words.h"

namespace tongs {
namespace {

[[noreturn]] void Fail(const std::string& name, const std::string& what) {
  throw IoError("mesh file ", name, ": ", what);
}

using io_text::IsSpace;
using Tokens = io_text::Words;  // over a line or a whole buffer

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

// ---- PLY (the cloud reader's parser, geometry/io/ply_format.h) ------------------------------

TriangleMesh ParsePly(std::string_view s, const std::string& name) {
  const std::string context = "mesh file " + name;
  const ply::Header h = ply::ParseHeader(s, context);
  ply::Body rd(s, h, context);
  TriangleMesh m;
  std::vector<uint32_t> poly;
  uint64_t n_vertices = 0;
  bool have_vertices = false;
  for (const ply::Element& el : h.elements) {
    // Every value takes at least 1 byte (binary) or 2 (ASCII digit + separator): reject counts
    // the remaining bytes cannot hold before reserving anything.
    std::size_t min_bytes = 0;
    for (const auto& p : el.props) min_bytes += ply::SizeOf(p.is_list() ? p.list_count : p.type);
    if (rd.ascii()) min_bytes = 2 * el.props.size();
    if (min_bytes > 0 && el.count > rd.remaining() / min_bytes)
      Fail(name, "truncated PLY: element '" + el.name + "' declares " + std::to_string(el.count) + " entries");
    const bool is_vertex = el.name == "vertex", is_face = el.name == "face";
    const int ix = el.Scalar("x"), iy = el.Scalar("y"), iz = el.Scalar("z");
    int iface = -1;
    for (std::size_t k = 0; k < el.props.size(); ++k)
      if (el.props[k].is_list() && (el.props[k].name == "vertex_indices" || el.props[k].name == "vertex_index"))
        iface = static_cast<int>(k);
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
    if (!is_vertex && !is_face) {
      for (uint64_t r = 0; r < el.count; ++r) rd.SkipEntry(el);
      continue;
    }
    for (uint64_t r = 0; r < el.count; ++r) {
      double xyz[3] = {0, 0, 0};
      for (std::size_t k = 0; k < el.props.size(); ++k) {
        const auto& p = el.props[k];
        if (p.is_list()) {
          const uint64_t c = rd.ListLength(p.list_count, 1'000'000);
          if (is_face && static_cast<int>(k) == iface) {
            poly.clear();
            for (uint64_t j = 0; j < c; ++j) {
              const double id = rd.Next(p.type);
              if (!(id >= 0 && id < static_cast<double>(n_vertices)) || id != std::floor(id))
                Fail(name, "PLY face " + std::to_string(r) + " has vertex index " + std::to_string(id) +
                               " out of range (" + std::to_string(n_vertices) + " vertices)");
              poly.push_back(static_cast<uint32_t>(id));
            }
            if (c < 3) Fail(name, "PLY face " + std::to_string(r) + " has fewer than 3 vertices");
            AddPolygon(m, poly);
          } else {
            rd.Skip(p.type, c);
          }
        } else {
          const double v = rd.Next(p.type);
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
