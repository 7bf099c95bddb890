#include "geometry/io/ply_format.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>

#include "geometry/error.h"
#include "geometry/io/words.h"

namespace tongs::ply {
namespace {

static_assert(std::endian::native == std::endian::little, "PLY reader assumes a little-endian host");

using io_text::IsSpace;
using io_text::Words;

std::string Cut(std::string_view s) { return std::string(s.substr(0, 32)); }

bool ParseCount(std::string_view t, uint64_t* v) {
  const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool ParseFloat(std::string_view t, float* v) {
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
}

}  // namespace

Type ParseType(std::string_view s) {
  if (s == "char" || s == "int8") return Type::kI8;
  if (s == "uchar" || s == "uint8") return Type::kU8;
  if (s == "short" || s == "int16") return Type::kI16;
  if (s == "ushort" || s == "uint16") return Type::kU16;
  if (s == "int" || s == "int32") return Type::kI32;
  if (s == "uint" || s == "uint32") return Type::kU32;
  if (s == "float" || s == "float32") return Type::kF32;
  if (s == "double" || s == "float64") return Type::kF64;
  return Type::kNone;
}

std::size_t SizeOf(Type t) {
  switch (t) {
    case Type::kI8: case Type::kU8: return 1;
    case Type::kI16: case Type::kU16: return 2;
    case Type::kI32: case Type::kU32: case Type::kF32: return 4;
    case Type::kF64: return 8;
    case Type::kNone: break;
  }
  return 0;
}

int Element::Scalar(std::string_view n, std::string_view alt) const {
  for (std::size_t p = 0; p < props.size(); ++p)
    if (!props[p].is_list() && (props[p].name == n || (!alt.empty() && props[p].name == alt)))
      return static_cast<int>(p);
  return -1;
}

Header ParseHeader(std::string_view bytes, const std::string& context) {
  auto fail = [&](const std::string& why) { return IoError(context, ": invalid PLY header: ", why); };
  if (bytes.substr(0, 3) != "ply") throw fail("missing 'ply' magic");
  Header h;
  bool have_format = false, first = true;
  std::size_t pos = 0;
  for (;;) {
    if (pos >= bytes.size()) throw fail("no end_header (truncated or not a PLY file)");
    if (pos > (1u << 16)) throw fail("header longer than 64 KiB");
    const std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string_view::npos) throw fail("no end_header (truncated)");
    std::string_view line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (first) {
      if (line != "ply") throw fail("first line must be 'ply'");
      first = false;
      continue;
    }
    Words w{line};
    const std::string_view key = w.Next();
    if (key.empty()) continue;
    if (key == "end_header") break;
    if (key == "comment" || key == "obj_info") {
      if (w.Next() == "viewpoint") {
        float v[3];
        for (float& c : v)
          if (!ParseFloat(w.Next(), &c) || !std::isfinite(c)) throw fail("bad viewpoint comment");
        h.viewpoint = Vec3f(v[0], v[1], v[2]);
      }
      continue;
    }
    if (key == "format") {
      const std::string_view f = w.Next();
      if (f == "ascii") h.format = Format::kAscii;
      else if (f == "binary_little_endian") h.format = Format::kBinaryLittleEndian;
      else if (f == "binary_big_endian") h.format = Format::kBinaryBigEndian;
      else throw fail("unknown format '" + Cut(f) + "'");
      have_format = true;
    } else if (key == "element") {
      Element e;
      e.name = std::string(w.Next());
      if (e.name.empty() || !ParseCount(w.Next(), &e.count)) throw fail("bad element line");
      h.elements.push_back(std::move(e));
    } else if (key == "property") {
      if (h.elements.empty()) throw fail("property before any element");
      Property p;
      const std::string_view t = w.Next();
      if (t == "list") {
        p.list_count = ParseType(w.Next());
        p.type = ParseType(w.Next());
        p.name = std::string(w.Next());
        if (p.list_count == Type::kNone || p.list_count == Type::kF32 || p.list_count == Type::kF64 ||
            p.type == Type::kNone)
          throw fail("bad list property");
      } else {
        p.type = ParseType(t);
        p.name = std::string(w.Next());
        if (p.type == Type::kNone || p.name.empty()) throw fail("bad property '" + Cut(t) + "'");
      }
      h.elements.back().props.push_back(std::move(p));
    } else {
      throw fail("unknown keyword '" + Cut(key) + "'");
    }
  }
  if (!have_format) throw fail("no format line");
  h.body = pos;
  return h;
}

Body::Body(std::string_view bytes, const Header& header, const std::string& context)
    : bytes_(bytes), pos_(std::min(header.body, bytes.size())), format_(header.format), context_(context) {}

double Body::Next(Type t) {
  if (format_ == Format::kAscii) return NextAscii();
  const std::size_t n = SizeOf(t);
  if (n > remaining()) throw IoError(context_, ": truncated PLY body at byte ", pos_);
  unsigned char b[8];
  std::memcpy(b, bytes_.data() + pos_, n);
  pos_ += n;
  if (format_ == Format::kBinaryBigEndian) std::reverse(b, b + n);
  switch (t) {
    case Type::kI8: { int8_t v; std::memcpy(&v, b, 1); return v; }
    case Type::kU8: return b[0];
    case Type::kI16: { int16_t v; std::memcpy(&v, b, 2); return v; }
    case Type::kU16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
    case Type::kI32: { int32_t v; std::memcpy(&v, b, 4); return v; }
    case Type::kU32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
    case Type::kF32: { float v; std::memcpy(&v, b, 4); return v; }
    case Type::kF64: { double v; std::memcpy(&v, b, 8); return v; }
    case Type::kNone: break;
  }
  return 0.0;
}

void Body::Skip(Type t, uint64_t count) {
  if (format_ == Format::kAscii) {
    for (uint64_t k = 0; k < count; ++k) NextAscii();
    return;
  }
  const std::size_t size = SizeOf(t);
  if (size != 0 && count > remaining() / size) throw IoError(context_, ": truncated PLY body at byte ", pos_);
  pos_ += static_cast<std::size_t>(count) * size;
}

uint64_t Body::ListLength(Type t, uint64_t max) {
  const double c = Next(t);
  if (!(c >= 0 && c <= static_cast<double>(max)) || c != std::floor(c))
    throw IoError(context_, ": corrupt PLY list length ", c);
  return static_cast<uint64_t>(c);
}

void Body::SkipEntry(const Element& e) {
  for (const Property& p : e.props) {
    if (p.is_list()) Skip(p.type, ListLength(p.list_count));
    else Skip(p.type, 1);
  }
}

double Body::NextAscii() {
  while (pos_ < bytes_.size() && IsSpace(bytes_[pos_])) ++pos_;
  if (pos_ >= bytes_.size()) throw IoError(context_, ": truncated PLY ascii body");
  const char* b = bytes_.data() + pos_;
  const char* e = bytes_.data() + bytes_.size();
  const char* t = b;
  while (t < e && !IsSpace(*t)) ++t;
  double v = 0.0;
  const char* start = (*b == '+') ? b + 1 : b;
  const auto r = std::from_chars(start, t, v);
  if (r.ec != std::errc() || r.ptr != t) {
    // from_chars does not take the "NaN" and "-nan" spellings some writers use.
    const std::string tok(b, static_cast<std::size_t>(std::min<std::ptrdiff_t>(t - b, 32)));
    if (tok == "nan" || tok == "NaN" || tok == "-nan") v = std::numeric_limits<double>::quiet_NaN();
    else throw IoError(context_, ": bad number '", tok, "' in PLY ascii body");
  }
  pos_ = static_cast<std::size_t>(t - bytes_.data());
  return v;
}

}  // namespace tongs::ply
