#include "geometry/io/cloud_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "geometry/error.h"
#include "geometry/random.h"

namespace tongs {
namespace {

namespace fs = std::filesystem;

std::string CloudsDir() { return std::string(TONGS_SHARED_DIR) + "/data/clouds"; }

std::vector<std::string> RealClouds() {
  std::vector<std::string> v;
  for (const auto& e : fs::directory_iterator(CloudsDir()))
    if (e.path().extension() == ".pcd") v.push_back(e.path().string());
  std::sort(v.begin(), v.end());
  return v;
}

// Independent header facts: POINTS, WIDTH, HEIGHT, DATA, VIEWPOINT translation.
struct HeaderFacts {
  std::size_t points = 0;
  int width = 0, height = 1;
  std::string data;
  float vp[3] = {0, 0, 0};
};
HeaderFacts ReadHeaderFacts(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  HeaderFacts h;
  for (std::string line; std::getline(f, line);) {
    std::istringstream ls(line);
    std::string k;
    ls >> k;
    if (k == "POINTS") ls >> h.points;
    if (k == "WIDTH") ls >> h.width;
    if (k == "HEIGHT") ls >> h.height;
    if (k == "VIEWPOINT") ls >> h.vp[0] >> h.vp[1] >> h.vp[2];
    if (k == "DATA") {
      ls >> h.data;
      break;
    }
  }
  return h;
}

// Counts points with a non-finite x, y or z in an ascii PCD body (fields x y z first).
std::size_t CountAsciiNonFinite(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line) && line.rfind("DATA", 0) != 0) {}
  std::size_t bad = 0;
  while (std::getline(f, line)) {
    std::istringstream ls(line);
    std::string t[3];
    ls >> t[0] >> t[1] >> t[2];
    for (auto& s : t) {
      if (!std::isfinite(std::strtod(s.c_str(), nullptr))) {
        ++bad;
        break;
      }
    }
  }
  return bad;
}

std::string TempPath(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("tongs_io_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

void ExpectSameCloud(const Cloud& a, const Cloud& b, bool normals) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.x.data(), b.x.data(), a.size() * 4));
  EXPECT_EQ(0, std::memcmp(a.y.data(), b.y.data(), a.size() * 4));
  EXPECT_EQ(0, std::memcmp(a.z.data(), b.z.data(), a.size() * 4));
  if (normals) {
    ASSERT_TRUE(b.has_normals());
    EXPECT_EQ(0, std::memcmp(a.nx.data(), b.nx.data(), a.size() * 4));
    EXPECT_EQ(0, std::memcmp(a.nz.data(), b.nz.data(), a.size() * 4));
  }
  ASSERT_FALSE(b.viewpoints.empty());
  EXPECT_EQ(a.viewpoints[0], b.viewpoints[0]);
}

TEST(CloudIo, EveryRealCloudMatchesItsHeader) {
  const auto files = RealClouds();
  ASSERT_GE(files.size(), 6u);
  for (const auto& path : files) {
    SCOPED_TRACE(path);
    const HeaderFacts h = ReadHeaderFacts(path);
    ReadInfo info;
    const Cloud c = ReadCloud(path, {}, &info);
    EXPECT_EQ(info.points_in_file, h.points);
    EXPECT_EQ(c.size() + info.dropped_non_finite, h.points);
    EXPECT_EQ(info.width, h.width);
    EXPECT_EQ(info.height, h.height);
    EXPECT_EQ(info.encoding, h.data);
    EXPECT_GT(c.size(), 0u);
    for (std::size_t i = 0; i < c.size(); ++i)
      ASSERT_TRUE(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i])) << i;
    EXPECT_EQ(c.viewpoints.at(0), Vec3f(h.vp[0], h.vp[1], h.vp[2]));
    // Organised clouds: source indices are pixel indices, strictly increasing.
    ASSERT_EQ(info.source_index.size(), c.size());
    for (std::size_t i = 1; i < c.size(); ++i) ASSERT_LT(info.source_index[i - 1], info.source_index[i]);
    EXPECT_LT(info.source_index.back(), h.points);
    if (h.data == "ascii") {
      EXPECT_EQ(info.dropped_non_finite, CountAsciiNonFinite(path));
    }
    if (h.height > 1) {
      EXPECT_GT(info.dropped_non_finite, 0u) << "organised Kinect clouds have NaN pixels";
    }
  }
}

TEST(CloudIo, KnownCounts) {
  // krylon.pcd is GPD's tutorial cloud: 4467 points, all finite (GPD SPEC (b)).
  ReadInfo info;
  const Cloud c = ReadCloud(CloudsDir() + "/krylon.pcd", {}, &info);
  EXPECT_EQ(c.size(), 4467u);
  EXPECT_EQ(info.dropped_non_finite, 0u);
  EXPECT_FLOAT_EQ(c.x[0], -0.002724f);
  EXPECT_FLOAT_EQ(c.z[1], -0.054329f);
}

TEST(CloudIo, RoundTripEveryFormat) {
  for (const auto& path : RealClouds()) {
    SCOPED_TRACE(path);
    Cloud c = ReadCloud(path);
    c.viewpoints[0] = Vec3f(0.25f, -0.5f, 1.0f);
    // Attach normals so they round-trip too.
    for (std::size_t i = 0; i < c.size(); ++i) c.set_normal(i, Vec3f(0.0f, 0.6f, 0.8f));
    c.set_has_normals(true);
    for (auto pcd : {PcdEncoding::kAscii, PcdEncoding::kBinary, PcdEncoding::kBinaryCompressed}) {
      const std::string out = TempPath("rt.pcd");
      WriteOptions wo;
      wo.pcd = pcd;
      WriteCloud(c, out, wo);
      ReadInfo info;
      ExpectSameCloud(c, ReadCloud(out, {}, &info), true);
      EXPECT_TRUE(info.had_normals);
    }
    for (auto ply : {PlyEncoding::kAscii, PlyEncoding::kBinaryLittleEndian}) {
      const std::string out = TempPath("rt.ply");
      WriteOptions wo;
      wo.ply = ply;
      WriteCloud(c, out, wo);
      ReadInfo info;
      ExpectSameCloud(c, ReadCloud(out, {}, &info), true);
      EXPECT_EQ(info.encoding, ply == PlyEncoding::kAscii ? "ascii" : "binary_little_endian");
    }
  }
}

TEST(CloudIo, PlyWithFacesAndNaNs) {
  const std::string p = TempPath("faces.ply");
  {
    std::ofstream f(p);
    f << "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 4\nproperty double x\nproperty double y\n"
         "property double z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
         "0 0 0 255\n1 0 0 0\nnan 1 0 3\n0 0 1 7\n3 0 1 2\n";
  }
  ReadInfo info;
  const Cloud c = ReadCloud(p, {}, &info);
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(info.dropped_non_finite, 1u);
  EXPECT_EQ(c.point(2), Vec3f(0, 0, 1));
  EXPECT_FALSE(c.has_normals());
  // Binary big endian with an element before the vertices.
  const std::string q = TempPath("be.ply");
  {
    std::ofstream f(q, std::ios::binary);
    f << "ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty list uchar float k\nelement vertex 2\n"
         "property float x\nproperty float y\nproperty float z\nend_header\n";
    auto be = [&](float v) {
      uint32_t u;
      std::memcpy(&u, &v, 4);
      const char b[4] = {static_cast<char>(u >> 24), static_cast<char>(u >> 16), static_cast<char>(u >> 8),
                         static_cast<char>(u)};
      f.write(b, 4);
    };
    f.put(2);
    be(1.0f);
    be(2.0f);
    for (float v : {1.5f, -2.0f, 3.0f, 4.0f, 5.0f, 6.25f}) be(v);
  }
  const Cloud d = ReadCloud(q);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d.point(0), Vec3f(1.5f, -2.0f, 3.0f));
  EXPECT_EQ(d.point(1), Vec3f(4.0f, 5.0f, 6.25f));
}

TEST(CloudIo, DepthImageToCloud) {
  DepthImage d;
  d.width = 64;
  d.height = 48;
  d.depth_m.assign(64 * 48, 0.0f);
  for (int v = 0; v < d.height; ++v)
    for (int u = 0; u < d.width; ++u)
      if ((u + v) % 7 != 0) d.depth_m[static_cast<std::size_t>(v * 64 + u)] = 0.5f + 0.001f * static_cast<float>(u);
  d.depth_m[5] = std::numeric_limits<float>::quiet_NaN();
  const Intrinsics K{50.0, 55.0, 31.5, 23.5};
  Isometry3 T = Isometry3::Identity();
  T.linear() = Eigen::AngleAxisd(0.3, Vec3(1, 0, 0)).toRotationMatrix();
  T.translation() = Vec3(0.1, -0.2, 0.9);
  ReadInfo info;
  const Cloud c = CloudFromDepth(d, K, T, &info);
  std::size_t valid = 0;
  for (float z : d.depth_m) valid += std::isfinite(z) && z > 0;
  ASSERT_EQ(c.size(), valid);
  EXPECT_EQ(info.dropped_non_finite, d.depth_m.size() - valid);
  EXPECT_EQ(info.width, 64);
  EXPECT_EQ(info.height, 48);
  EXPECT_TRUE(c.viewpoints[0].isApprox(Vec3f(0.1f, -0.2f, 0.9f)));
  for (std::size_t i = 0; i < c.size(); i += 37) {
    const int pix = static_cast<int>(info.source_index[i]);
    const int u = pix % 64, v = pix / 64;
    const double z = d.depth_m[static_cast<std::size_t>(pix)];
    const Vec3 p_camera((u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z);
    const Vec3 p_base = T * p_camera;
    EXPECT_NEAR(c.x[i], p_base.x(), 1e-5);
    EXPECT_NEAR(c.y[i], p_base.y(), 1e-5);
    EXPECT_NEAR(c.z[i], p_base.z(), 1e-5);
  }
  // Through files: .npy is exact, .png is quantised to 1 mm.
  for (const char* name : {"depth.npy", "depth.png"}) {
    SCOPED_TRACE(name);
    const std::string p = TempPath(name);
    WriteDepthImage(d, p);
    ReadOptions ro;
    ro.intrinsics = K;
    ro.T_base_file = T;
    ReadInfo fi;
    const Cloud f = ReadCloud(p, ro, &fi);
    ASSERT_EQ(f.size(), c.size());
    const float tol = std::string(name).find("png") != std::string::npos ? 0.0006f : 0.0f;
    for (std::size_t i = 0; i < f.size(); ++i) {
      ASSERT_EQ(fi.source_index[i], info.source_index[i]);
      ASSERT_NEAR(f.z[i], c.z[i], tol * 1.5f + 1e-7f);
    }
  }
  ReadOptions no_k;
  const std::string p = TempPath("depth.npy");
  EXPECT_THROW(ReadCloud(p, no_k), Error);
}

TEST(CloudIo, RawArrays) {
  const std::vector<float> pts = {0, 0, 0, 1, 2, 3, std::nanf(""), 0, 0, 4, 5, 6};
  const std::vector<float> nrm = {0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 0, 0};
  ReadInfo info;
  const Cloud c = CloudFromArrays(pts, nrm, Vec3f(0, 0, 2), &info);
  ASSERT_EQ(c.size(), 3u);
  EXPECT_TRUE(c.has_normals());
  EXPECT_EQ(c.point(2), Vec3f(4, 5, 6));
  EXPECT_EQ(c.normal(1), Vec3f(0, 1, 0));
  EXPECT_EQ(c.viewpoints[0], Vec3f(0, 0, 2));
  EXPECT_EQ(info.source_index, (std::vector<uint32_t>{0, 1, 3}));
  EXPECT_THROW(CloudFromArrays(std::vector<float>{1, 2}), Error);
  EXPECT_THROW(CloudFromArrays(pts, std::vector<float>{1, 2, 3}), Error);
}

void ExpectIoError(const std::string& path, const std::string& cause_substring) {
  try {
    ReadCloud(path);
    ADD_FAILURE() << "no error for " << path;
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(cause_substring), std::string::npos) << e.what();
  }
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string FileBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

TEST(CloudIo, EmptyMissingGarbage) {
  for (const char* ext : {".pcd", ".ply", ".npy", ".png"}) {
    const std::string p = TempPath(std::string("empty") + ext);
    WriteBytes(p, "");
    ReadOptions ro;
    ro.intrinsics = {500, 500, 320, 240};
    try {
      ReadCloud(p, ro);
      ADD_FAILURE() << p;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kIo);
      EXPECT_NE(std::string(e.what()).find("empty"), std::string::npos) << e.what();
    }
  }
  ExpectIoError(TempPath("does_not_exist.pcd"), "cannot open");
  std::string garbage(5000, '\0');
  for (std::size_t i = 0; i < garbage.size(); ++i) garbage[i] = static_cast<char>(RandomBits(9, i) & 0xff);
  WriteBytes(TempPath("garbage.pcd"), garbage);
  ExpectIoError(TempPath("garbage.pcd"), "PCD");
  WriteBytes(TempPath("garbage.ply"), garbage);
  ExpectIoError(TempPath("garbage.ply"), "PLY");
  // A header promising far more points than the file holds.
  WriteBytes(TempPath("huge.pcd"), "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 100000000\n"
                                   "HEIGHT 1\nPOINTS 100000000\nDATA binary\n\x01\x02");
  ExpectIoError(TempPath("huge.pcd"), "truncated");
  EXPECT_THROW(ReadCloud(TempPath("x.xyz")), Error);
}

// Many random truncations and byte flips of every format: each read either succeeds with finite
// points or throws tongs::Error; anything else (crash, other exception) fails. Run under ASan in
// the debug-asan build.
TEST(CloudIo, FuzzTruncationsAndByteFlips) {
  Cloud base = ReadCloud(CloudsDir() + "/milk.pcd");
  // Keep it small so the loop is fast; normals exercise more fields.
  std::vector<uint8_t> keep(base.size(), 0);
  for (std::size_t i = 0; i < base.size(); i += 40) keep[i] = 1;
  base.Compact(keep);
  for (std::size_t i = 0; i < base.size(); ++i) base.set_normal(i, Vec3f(0, 0, 1));
  base.set_has_normals(true);
  struct Variant {
    std::string name;
    WriteOptions wo;
  };
  std::vector<Variant> variants;
  for (auto e : {PcdEncoding::kAscii, PcdEncoding::kBinary, PcdEncoding::kBinaryCompressed}) {
    WriteOptions w;
    w.pcd = e;
    variants.push_back({"v.pcd", w});
  }
  for (auto e : {PlyEncoding::kAscii, PlyEncoding::kBinaryLittleEndian}) {
    WriteOptions w;
    w.ply = e;
    variants.push_back({"v.ply", w});
  }
  // Depth formats.
  DepthImage d;
  d.width = 20;
  d.height = 10;
  d.depth_m.assign(200, 0.7f);
  ReadOptions depth_ro;
  depth_ro.intrinsics = {500, 500, 10, 5};
  int iteration = 0, errors = 0, successes = 0;
  auto attempt = [&](const std::string& path, const std::string& bytes, const ReadOptions& ro) {
    WriteBytes(path, bytes);
    try {
      const Cloud c = ReadCloud(path, ro);
      for (std::size_t i = 0; i < c.size(); ++i)
        ASSERT_TRUE(std::isfinite(c.x[i]) && std::isfinite(c.y[i]) && std::isfinite(c.z[i]));
      ++successes;
    } catch (const Error& e) {
      ASSERT_TRUE(e.code() == ErrorCode::kIo || e.code() == ErrorCode::kInvalidInput) << e.what();
      ASSERT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      ++errors;
    }
  };
  std::vector<std::pair<std::string, ReadOptions>> files;
  for (std::size_t v = 0; v < variants.size(); ++v) {
    const std::string p = TempPath("src" + std::to_string(v) + variants[v].name);
    WriteCloud(base, p, variants[v].wo);
    files.push_back({p, ReadOptions{}});
  }
  for (const char* name : {"src.npy", "src.png"}) {
    const std::string p = TempPath(name);
    WriteDepthImage(d, p);
    files.push_back({p, depth_ro});
  }
  for (std::size_t f = 0; f < files.size(); ++f) {
    const std::string orig = FileBytes(files[f].first);
    ASSERT_FALSE(orig.empty());
    const std::string target = TempPath("fuzz" + fs::path(files[f].first).extension().string());
    for (int t = 0; t < 150; ++t, ++iteration) {
      std::string b = orig;
      const uint64_t key = f * 1000 + static_cast<uint64_t>(t);
      if (t % 3 != 1) b.resize(RandomBelow(static_cast<uint32_t>(orig.size()), 77, key, 0));  // truncate
      if (t % 3 != 0 && !b.empty()) {                                                         // flip bytes
        const int flips = 1 + static_cast<int>(RandomBelow(8, 77, key, 1));
        for (int k = 0; k < flips; ++k) {
          // Half of the flips land in the first 400 bytes (the header), half anywhere.
          const uint32_t span = (k % 2 == 0) ? static_cast<uint32_t>(std::min<std::size_t>(400, b.size()))
                                             : static_cast<uint32_t>(b.size());
          b[RandomBelow(span, 77, key, 2 + static_cast<uint64_t>(k))] ^=
              static_cast<char>(1 + RandomBelow(255, 77, key, 100 + static_cast<uint64_t>(k)));
        }
      }
      attempt(target, b, files[f].second);
      if (HasFatalFailure()) return;
    }
  }
  EXPECT_EQ(iteration, 150 * static_cast<int>(files.size()));
  EXPECT_GT(errors, iteration / 3);  // truncations must mostly be detected
  EXPECT_GT(successes, 0);           // flips inside values are still valid clouds
}

}  // namespace
}  // namespace tongs
