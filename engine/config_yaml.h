// YAML binding for the VisitFields convention (geometry/config_fields.h).
//
// Internal header (yaml-cpp stays out of the public API): engine/config.cc instantiates it for
// PlannerConfig, tests instantiate it for small structs. Three visitors over one field list:
//   YamlReader — assigns fields from a node; unknown keys and wrong types are errors naming the
//                full dotted path and the offending value;
//   YamlWriter — emits the effective config (`tongs config --dump`);
//   the same traversal order, so a dump reads back to an identical struct.
#pragma once

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cstdint>
#include <limits>
#include <set>
#include <span>
#include <string>
#include <type_traits>

#include "geometry/config_fields.h"
#include "geometry/error.h"

namespace tongs::config {

class YamlReader {
 public:
  YamlReader(const YAML::Node& node, std::string prefix) : node_(node), prefix_(std::move(prefix)) {
    if (node_ && !node_.IsNull() && !node_.IsMap())
      throw InvalidInput(Where(), " must be a mapping, got '", Scalar(node_), "'");
  }

  template <class T>
  void operator()(const char* name, T& field) {
    seen_.insert(name);
    if (!node_ || node_.IsNull()) return;
    const YAML::Node child = node_[name];
    if (!child) return;
    const std::string path = Join(name);
    if constexpr (std::is_same_v<T, bool>) {
      field = As<bool>(child, path, "true or false");
    } else if constexpr (std::is_integral_v<T>) {
      // Read as long double range-checked integer: YAML "3.5" or "-1" for unsigned is an error.
      const std::string s = ScalarOf(child, path);
      long long v = 0;
      try {
        std::size_t pos = 0;
        v = std::stoll(s, &pos, 0);
        if (pos != s.size()) throw std::invalid_argument(s);
      } catch (const std::exception&) {
        throw InvalidInput(path, " must be an integer, got '", s, "'");
      }
      if (v < static_cast<long long>(std::numeric_limits<T>::min()) ||
          (v > 0 && static_cast<unsigned long long>(v) > static_cast<unsigned long long>(std::numeric_limits<T>::max())))
        throw InvalidInput(path, " is out of range, got ", s);
      field = static_cast<T>(v);
    } else if constexpr (std::is_floating_point_v<T>) {
      field = As<T>(child, path, "a number");
    } else if constexpr (std::is_same_v<T, std::string>) {
      field = ScalarOf(child, path);
    } else {
      YamlReader sub(child, path);
      field.VisitFields(sub);
      sub.CheckUnknown();
    }
  }

  template <class E, std::size_t N>
  void Enum(const char* name, E& field, const EnumEntry<E> (&table)[N]) {
    seen_.insert(name);
    if (!node_ || node_.IsNull() || !node_[name]) return;
    const std::string path = Join(name);
    const std::string s = ScalarOf(node_[name], path);
    if (const E* v = EnumFromName(table, s)) {
      field = *v;
      return;
    }
    std::string choices;
    for (const auto& e : table) {
      if (!choices.empty()) choices.push_back('|');
      choices.append(e.name);
    }
    throw InvalidInput(path, " must be one of ", choices, ", got '", s, "'");
  }

  void CheckUnknown() const {
    if (!node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      // A mapping or sequence used as a key ("{a: 1}: 2") has no string form: as<std::string>()
      // would throw YAML::TypedBadConversion past ParseConfig (found by fuzz/, config_yaml).
      if (!kv.first.IsScalar()) throw InvalidInput(Where(), " has a key that is not a scalar");
      const std::string key = kv.first.Scalar();
      if (!seen_.count(key))
        throw InvalidInput("unknown config key '", Join(key), "'");
    }
  }

 private:
  // Dotted path of a child key. Appends instead of operator+ chains: GCC 12 raises a false
  // -Wrestrict on inlined string concatenation (a CI -Werror build would fail on it).
  std::string Join(std::string_view key) const {
    std::string path;
    path.reserve(prefix_.size() + 1 + key.size());
    path.append(prefix_);
    if (!prefix_.empty()) path.push_back('.');
    path.append(key);
    return path;
  }
  std::string Where() const { return prefix_.empty() ? std::string("config") : prefix_; }
  static std::string Scalar(const YAML::Node& n) { return n.IsScalar() ? n.Scalar() : std::string("<non-scalar>"); }
  static std::string ScalarOf(const YAML::Node& n, const std::string& path) {
    if (!n.IsScalar()) throw InvalidInput(path, " must be a scalar value");
    return n.Scalar();
  }
  template <class T>
  static T As(const YAML::Node& n, const std::string& path, const char* what) {
    const std::string s = ScalarOf(n, path);
    try {
      return n.as<T>();
    } catch (const YAML::Exception&) {
      throw InvalidInput(path, " must be ", what, ", got '", s, "'");
    }
  }

  YAML::Node node_;
  std::string prefix_;
  std::set<std::string> seen_;
};

class YamlWriter {
 public:
  explicit YamlWriter(YAML::Emitter& out) : out_(out) {}

  template <class T>
  void operator()(const char* name, const T& field) {
    out_ << YAML::Key << name;
    if constexpr (std::is_same_v<T, bool> || std::is_integral_v<T> || std::is_same_v<T, std::string>) {
      if constexpr (std::is_same_v<T, uint8_t> || std::is_same_v<T, int8_t>)
        out_ << YAML::Value << static_cast<int>(field);
      else
        out_ << YAML::Value << field;
    } else if constexpr (std::is_floating_point_v<T>) {
      // Shortest text that reads back to the same value (0.003f prints as 0.003, not 0.00300000003).
      char buf[64];
      const auto res = std::to_chars(buf, buf + sizeof buf, field);
      out_ << YAML::Value << std::string(buf, res.ptr);
    } else {
      out_ << YAML::Value << YAML::BeginMap;
      const_cast<T&>(field).VisitFields(*this);
      out_ << YAML::EndMap;
    }
  }

  template <class E, std::size_t N>
  void Enum(const char* name, const E& field, const EnumEntry<E> (&table)[N]) {
    out_ << YAML::Key << name << YAML::Value << std::string(EnumName(table, field));
  }

 private:
  YAML::Emitter& out_;
};

/// Reads `cfg` from YAML text; throws tongs::Error(kInvalidInput) naming the bad key/value.
template <class Config>
void ReadYaml(const std::string& text, Config& cfg, const std::string& source = "config") {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InvalidInput(source, ": YAML parse error at line ", e.mark.line + 1, ": ", e.msg);
  }
  YamlReader r(root, "");
  cfg.VisitFields(r);
  r.CheckUnknown();
}

template <class Config>
std::string WriteYaml(const Config& cfg) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  YamlWriter w(out);
  const_cast<Config&>(cfg).VisitFields(w);
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace tongs::config
