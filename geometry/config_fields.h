// The config convention every component follows (STYLE.md §3).
//
// A config struct has in-class defaults with a `///<` comment and unit, and two members:
//
//   template <class V> void VisitFields(V& v) {
//     v("leaf_m", leaf_m);                   // bool, integers, float, double, std::string,
//     v("sampler", sampler);                 //   nested structs with their own VisitFields,
//     v.Enum("mode", mode, kModeNames);      //   enums through a name table,
//   }
//   void Validate(std::string_view prefix) const;   // TONGS_CHECK with prefix + field + value
//
// engine/config.cc turns VisitFields into the YAML reader (unknown keys are errors), the
// dumper (`tongs config --dump`) and the CLI overrides; nothing else knows field names.
#pragma once

#include <cstddef>
#include <span>
#include <string_view>

namespace tongs {

template <class E>
struct EnumEntry {
  std::string_view name;
  E value;
};

/// Name of an enum value in a table (for messages and dumps); "?" when absent.
template <class E, std::size_t N>
constexpr std::string_view EnumName(const EnumEntry<E> (&table)[N], E v) {
  for (const auto& e : table)
    if (e.value == v) return e.name;
  return "?";
}

/// The value named `name` in a table, or nullptr when no entry has that name.
template <class E, std::size_t N>
constexpr const E* EnumFromName(const EnumEntry<E> (&table)[N], std::string_view name) {
  for (const auto& e : table)
    if (e.name == name) return &e.value;
  return nullptr;
}

}  // namespace tongs
