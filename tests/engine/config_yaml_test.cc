#include "engine/config_yaml.h"

#include <gtest/gtest.h>

#include <string>

namespace tongs {
namespace {

enum class Color { kRed, kBlue };
inline constexpr EnumEntry<Color> kColorNames[] = {{"red", Color::kRed}, {"blue", Color::kBlue}};

struct Inner {
  double min_z = 0.0;  ///< [m]
  double max_z = 1.0;  ///< [m]
  template <class V>
  void VisitFields(V& v) {
    v("min_z", min_z);
    v("max_z", max_z);
  }
  void Validate(std::string_view p) const {
    TONGS_CHECK(min_z < max_z, p, "min_z must be < ", p, "max_z, got ", min_z, " >= ", max_z);
  }
};

struct Outer {
  int samples = 30;
  uint32_t seed = 7;
  bool flag = false;
  float ratio = 0.5f;
  std::string name = "x";
  Color color = Color::kRed;
  Inner workspace;
  template <class V>
  void VisitFields(V& v) {
    v("samples", samples);
    v("seed", seed);
    v("flag", flag);
    v("ratio", ratio);
    v("name", name);
    v.Enum("color", color, kColorNames);
    v("workspace", workspace);
  }
};

std::string ErrorOf(const std::string& yaml) {
  Outer o;
  try {
    config::ReadYaml(yaml, o);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
    return e.what();
  }
  return "";
}

TEST(ConfigYaml, ReadsEveryFieldType) {
  Outer o;
  config::ReadYaml("samples: 500\nseed: 42\nflag: true\nratio: 0.25\nname: krylon\ncolor: blue\n"
                   "workspace: {min_z: -0.1, max_z: 0.4}\n", o);
  EXPECT_EQ(o.samples, 500);
  EXPECT_EQ(o.seed, 42u);
  EXPECT_TRUE(o.flag);
  EXPECT_FLOAT_EQ(o.ratio, 0.25f);
  EXPECT_EQ(o.name, "krylon");
  EXPECT_EQ(o.color, Color::kBlue);
  EXPECT_DOUBLE_EQ(o.workspace.min_z, -0.1);
  EXPECT_DOUBLE_EQ(o.workspace.max_z, 0.4);
}

TEST(ConfigYaml, AbsentKeysKeepDefaults) {
  Outer o;
  config::ReadYaml("{}", o);
  EXPECT_EQ(o.samples, 30);
  config::ReadYaml("", o);
  EXPECT_EQ(o.samples, 30);
}

TEST(ConfigYaml, ErrorsNameTheFieldAndValue) {
  EXPECT_EQ(ErrorOf("sampels: 3"), "unknown config key 'sampels'");
  EXPECT_EQ(ErrorOf("workspace: {min_zz: 1}"), "unknown config key 'workspace.min_zz'");
  EXPECT_EQ(ErrorOf("samples: many"), "samples must be an integer, got 'many'");
  EXPECT_EQ(ErrorOf("samples: 2.5"), "samples must be an integer, got '2.5'");
  EXPECT_EQ(ErrorOf("seed: -1"), "seed is out of range, got -1");
  EXPECT_EQ(ErrorOf("flag: maybe"), "flag must be true or false, got 'maybe'");
  EXPECT_EQ(ErrorOf("ratio: fast"), "ratio must be a number, got 'fast'");
  EXPECT_EQ(ErrorOf("color: green"), "color must be one of red|blue, got 'green'");
  EXPECT_EQ(ErrorOf("workspace: 3"), "workspace must be a mapping, got '3'");
  EXPECT_EQ(ErrorOf("samples: [1, 2]"), "samples must be a scalar value");
  EXPECT_NE(ErrorOf("samples: [1, 2").find("YAML parse error at line 1"), std::string::npos);
}

TEST(ConfigYaml, ValidateMessageNamesFieldAndValues) {
  Inner in;
  in.min_z = 0.5;
  in.max_z = 0.2;
  try {
    in.Validate("workspace.");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "workspace.min_z must be < workspace.max_z, got 0.5 >= 0.2");
  }
}

TEST(ConfigYaml, DumpReadsBackIdentically) {
  Outer a;
  a.samples = 123;
  a.ratio = 0.1f;  // not exactly representable: max_digits10 must round-trip it
  a.color = Color::kBlue;
  a.workspace.max_z = 0.30000000000000004;
  const std::string text = config::WriteYaml(a);
  Outer b;
  config::ReadYaml(text, b);
  EXPECT_EQ(b.samples, 123);
  EXPECT_EQ(b.ratio, a.ratio);
  EXPECT_EQ(b.color, Color::kBlue);
  EXPECT_EQ(b.workspace.max_z, a.workspace.max_z);
  EXPECT_EQ(config::WriteYaml(b), text);
}

}  // namespace
}  // namespace tongs
