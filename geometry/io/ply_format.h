// The PLY format (Turk's polygon file format) as both readers see it: geometry/io's cloud
// reader and sim/'s mesh reader parse the same header and read the same body through this one
// parser (internal: not part of the public API). Every malformed input is an IoError naming
// `context` (the file), every read of the body is bounds-checked.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/types.h"

namespace tongs::ply {

enum class Type : uint8_t { kNone, kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };

/// The type a header names ("uchar", "uint8", "float32", ...); kNone for anything else.
Type ParseType(std::string_view name);
/// Bytes of one binary value; 0 for kNone.
std::size_t SizeOf(Type t);

struct Property {
  std::string name;
  Type type = Type::kNone;        ///< scalar type, or the item type of a list
  Type list_count = Type::kNone;  ///< the list's count type; kNone for a scalar property
  bool is_list() const { return list_count != Type::kNone; }
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> props;
  /// The index of the scalar property called `name` (or `alt`), -1 if none.
  int Scalar(std::string_view name, std::string_view alt = {}) const;
};

enum class Format { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct Header {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  std::size_t body = 0;            ///< byte offset of the body (just past "end_header\n")
  std::optional<Vec3f> viewpoint;  ///< "comment viewpoint x y z", as tongs' own writer puts it
};

/// Parses the header at the start of `bytes`: "ply", one format line, elements with their
/// properties, comments and obj_info lines, "end_header". Throws IoError(context, ": invalid PLY
/// header: ", why) on anything else.
Header ParseHeader(std::string_view bytes, const std::string& context);

/// Sequential reader of the values of a body. Ascii values are whitespace-separated numbers
/// ("nan" reads as NaN); binary values of either byte order.
class Body {
 public:
  Body(std::string_view bytes, const Header& header, const std::string& context);
  double Next(Type t);
  void Skip(Type t, uint64_t count);
  /// Reads a list's length (count type t): an integer in [0, max], else an IoError.
  uint64_t ListLength(Type t, uint64_t max = 1'000'000'000);
  /// Skips every value of one entry of `e`.
  void SkipEntry(const Element& e);
  std::size_t remaining() const { return bytes_.size() - pos_; }
  bool ascii() const { return format_ == Format::kAscii; }

 private:
  double NextAscii();
  std::string_view bytes_;
  std::size_t pos_;
  Format format_;
  const std::string& context_;
};

}  // namespace tongs::ply
