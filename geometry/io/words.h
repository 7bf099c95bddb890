// Whitespace-separated words of a text buffer, for the text formats' readers (PLY headers and
// ascii bodies, OBJ, ascii STL). Internal: not part of the public API.
#pragma once

#include <cstddef>
#include <string_view>

namespace tongs::io_text {

/// The C locale's white space: space, \t, \n, \v, \f, \r.
constexpr bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

/// Sequential words of `s`; Next() returns an empty view at the end.
struct Words {
  std::string_view s;
  std::size_t pos = 0;
  std::string_view Next() {
    while (pos < s.size() && IsSpace(s[pos])) ++pos;
    const std::size_t b = pos;
    while (pos < s.size() && !IsSpace(s[pos])) ++pos;
    return s.substr(b, pos - b);
  }
};

}  // namespace tongs::io_text
