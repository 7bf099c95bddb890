#include "sim/mesh_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "geometry/random.h"

namespace tongs {
namespace {

const std::string kMeshes = std::string(TONGS_SHARED_DIR) + "/data/meshes/";

// Extents from ../shared/data/MANIFEST.md (after the stated scale), to the table's 1 mm.
struct Expected { const char* file; double scale; double ex, ey, ez; std::size_t faces; };
const Expected kManifest[] = {
    {"ycb_002_master_chef_can.stl", 1, 0.103, 0.102, 0.140, 16384},
    {"ycb_003_cracker_box.stl", 1, 0.072, 0.164, 0.213, 16384},
    {"ycb_011_banana.stl", 1, 0.109, 0.178, 0.037, 16384},
    {"ycb_048_hammer.stl", 1, 0.182, 0.333, 0.033, 16384},
    {"pybullet_random_100.obj", 0.015, 0.093, 0.092, 0.092, 314},
    {"pybullet_random_900.obj", 0.015, 0.093, 0.123, 0.091, 318},
};

TEST(MeshIo, SharedMeshesMatchTheManifest) {
  for (const auto& e : kManifest) {
    const TriangleMesh m = LoadMesh(kMeshes + e.file, e.scale);
    const Vec3 ext = Bounds(m).extent();
    EXPECT_NEAR(ext.x(), e.ex, 0.0011) << e.file;
    EXPECT_NEAR(ext.y(), e.ey, 0.0011) << e.file;
    EXPECT_NEAR(ext.z(), e.ez, 0.0011) << e.file;
    EXPECT_LE(m.num_triangles(), e.faces) << e.file;             // degenerate faces dropped
    EXPECT_GE(m.num_triangles() + 8, e.faces) << e.file;
    EXPECT_GT(SignedVolume(m), 0.0) << e.file << " should be outward oriented";
  }
}

TEST(MeshIo, EveryMeshInTheSharedSetLoads) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kMeshes)) {
    const std::string p = entry.path().string();
    const double scale = entry.path().extension() == ".obj" ? 0.015 : 1.0;
    const TriangleMesh m = LoadMesh(p, scale);
    EXPECT_GT(m.num_triangles(), 100u) << p;
    const Vec3 ext = Bounds(m).extent();
    EXPECT_GT(ext.maxCoeff(), 0.015) << p;
    EXPECT_LT(ext.maxCoeff(), 0.40) << p << ": units should be metres";
    // STL welding: a closed 16k-face scan has ~half as many vertices as faces.
    if (entry.path().extension() == ".stl") {
      EXPECT_LT(m.num_vertices(), m.num_triangles()) << p;
    }
    ++n;
  }
  EXPECT_EQ(n, 44);
}

TEST(MeshIo, BinaryStlRoundTrip) {
  const TriangleMesh box = MakeBox(Vec3(0.01, 0.02, 0.03));
  const TriangleMesh back = ParseMesh(EncodeBinaryStl(box), MeshFormat::kStl);
  ASSERT_EQ(back.num_triangles(), 12u);
  EXPECT_EQ(back.num_vertices(), 8u);
  EXPECT_NEAR(SignedVolume(back), SignedVolume(box), 1e-15);
}

TEST(MeshIo, AsciiStlObjAndPly) {
  const std::string stl =
      "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n"
      "  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 1 0 0\n   vertex 1 1 0\n   vertex 0 1 0\n"
      "  endloop\n endfacet\nendsolid t\n";
  const TriangleMesh s = ParseMesh(stl, MeshFormat::kStl);
  EXPECT_EQ(s.num_triangles(), 2u);
  EXPECT_EQ(s.num_vertices(), 4u);

  // Quad with v/vt/vn syntax, negative indices, comments and a degenerate face.
  const std::string obj =
      "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -3//1\n";
  const TriangleMesh o = ParseMesh(obj, MeshFormat::kObj);
  ASSERT_EQ(o.num_triangles(), 2u);
  EXPECT_EQ(o.triangles[1][2], 3u);

  const std::string ply_ascii =
      "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n4 0 1 2 3\n";
  const TriangleMesh pa = ParseMesh(ply_ascii, MeshFormat::kPly);
  EXPECT_EQ(pa.num_triangles(), 2u);
  EXPECT_FLOAT_EQ(pa.vertices[2].y(), 1.0f);

  for (bool big : {false, true}) {
    std::string ply = std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
                      " 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n"
                      "element face 1\nproperty list uchar uint vertex_indices\nend_header\n";
    auto put = [&](auto v) {
      char b[sizeof(v)];
      std::memcpy(b, &v, sizeof(v));
      if (big) std::reverse(b, b + sizeof(v));
      ply.append(b, sizeof(v));
    };
    const double xyz[9] = {0, 0, 0, 0.5, 0, 0, 0, 0.25, 0};
    for (double v : xyz) put(v);
    put(uint8_t{3});
    for (uint32_t i : {0u, 1u, 2u}) put(i);
    const TriangleMesh pb = ParseMesh(ply, MeshFormat::kPly);
    ASSERT_EQ(pb.num_triangles(), 1u) << big;
    EXPECT_FLOAT_EQ(pb.vertices[1].x(), 0.5f) << big;
    EXPECT_FLOAT_EQ(pb.vertices[2].y(), 0.25f) << big;
  }
}

// One PLY parser serves both readers (geometry/io/ply_format.h): a mesh file read as a point
// cloud gives its vertices, in every encoding, with an element before "vertex" and the faces
// after it; the same header error reads the same in both.
TEST(MeshIo, PlyVerticesAreWhatTheCloudReaderReads) {
  const TriangleMesh box = MakeBox(Vec3(0.1, 0.2, 0.3));
  for (const char* format : {"ascii", "binary_little_endian", "binary_big_endian"}) {
    SCOPED_TRACE(format);
    const bool ascii = std::string(format) == "ascii", big = std::string(format) == "binary_big_endian";
    std::string ply = std::string("ply\nformat ") + format + " 1.0\ncomment viewpoint 0 0 1\nelement camera 1\n" +
                      "property list uchar float params\nelement vertex " + std::to_string(box.vertices.size()) +
                      "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
                      std::to_string(box.num_triangles()) + "\nproperty list uchar int vertex_indices\nend_header\n";
    auto put = [&](auto v) {
      if (ascii) {
        ply += std::to_string(+v) + " ";
        return;
      }
      char b[sizeof(v)];
      std::memcpy(b, &v, sizeof(v));
      if (big) std::reverse(b, b + sizeof(v));
      ply.append(b, sizeof(v));
    };
    put(uint8_t{2});
    put(1.5f);
    put(-2.0f);
    for (const Vec3f& v : box.vertices)
      for (int a = 0; a < 3; ++a) put(v[a]);
    for (const auto& t : box.triangles) {
      put(uint8_t{3});
      for (uint32_t i : t) put(static_cast<int32_t>(i));
    }
    const TriangleMesh m = ParseMesh(ply, MeshFormat::kPly);
    const std::string path = (std::filesystem::temp_directory_path() / "tongs_mesh_as_cloud.ply").string();
    {
      std::ofstream f(path, std::ios::binary | std::ios::trunc);
      f << ply;
    }
    const Cloud c = ReadCloud(path);
    ASSERT_EQ(c.size(), m.vertices.size());
    ASSERT_EQ(m.num_triangles(), box.num_triangles());
    EXPECT_EQ(c.viewpoints[0], Vec3f(0, 0, 1));
    for (std::size_t i = 0; i < c.size(); ++i) {
      EXPECT_EQ(c.point(i), m.vertices[i]) << i;
      if (!ascii) {
        EXPECT_EQ(m.vertices[i], box.vertices[i]) << i;
      }
    }
    std::filesystem::remove(path);
  }
  for (const std::string bad : {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nsize 3\nend_header\n",
                                "ply\nformat binary 1.0\nend_header\n", "ply\nelement vertex 1\nend_header\n"}) {
    std::string mesh_error, cloud_error;
    try {
      ParseMesh(bad, MeshFormat::kPly, "m");
    } catch (const Error& e) {
      mesh_error = e.what();
    }
    const std::string path = (std::filesystem::temp_directory_path() / "tongs_bad_header.ply").string();
    {
      std::ofstream f(path, std::ios::binary | std::ios::trunc);
      f << bad;
    }
    try {
      ReadCloud(path);
    } catch (const Error& e) {
      cloud_error = e.what();
    }
    std::filesystem::remove(path);
    const std::size_t m = mesh_error.find("invalid PLY header"), c = cloud_error.find("invalid PLY header");
    ASSERT_NE(m, std::string::npos) << mesh_error;
    ASSERT_NE(c, std::string::npos) << cloud_error;
    EXPECT_EQ(mesh_error.substr(m), cloud_error.substr(c));
  }
}

void ExpectIoError(const std::string& bytes, MeshFormat f, const std::string& fragment) {
  try {
    ParseMesh(bytes, f, "x");
    ADD_FAILURE() << "expected an error containing '" << fragment << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(MeshIo, BadFilesGiveClearErrors) {
  ExpectIoError("", MeshFormat::kObj, "empty file");
  ExpectIoError("v 0 0 0\nf 1 2 3\n", MeshFormat::kObj, "out of range");
  ExpectIoError("v 0 0 nan\n", MeshFormat::kObj, "bad vertex");
  ExpectIoError("v 0 0 0\n", MeshFormat::kObj, "no triangles");
  std::string stl = EncodeBinaryStl(MakeBox(Vec3(1, 1, 1)));
  ExpectIoError(stl.substr(0, stl.size() - 7), MeshFormat::kStl, "truncated binary STL");
  ExpectIoError("hello", MeshFormat::kStl, "not an STL");
  ExpectIoError("ply\nformat ascii 1.0\nelement vertex 1000000\nproperty float x\nend_header\n1 2 3\n",
                MeshFormat::kPly, "truncated PLY");
  ExpectIoError("PLY", MeshFormat::kPly, "magic");
  try {
    LoadMesh("/nonexistent/m.obj");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/m.obj"), std::string::npos);
  }
  try {
    LoadMesh("m.xyz");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
  }
  EXPECT_THROW(LoadMesh(kMeshes + "pybullet_random_100.obj", 0.0), Error);
}

// Truncations and byte flips of real files: every outcome is a mesh with valid indices or a
// tongs::Error, never a crash (run under ASan in the debug-asan preset).
TEST(MeshIo, FuzzedFilesNeverCrash) {
  std::vector<std::pair<std::string, MeshFormat>> seeds;
  auto read = [](const std::string& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  seeds.push_back({read(kMeshes + "pybullet_random_100.obj"), MeshFormat::kObj});
  seeds.push_back({EncodeBinaryStl(MakeSphere(0.1, 6, 8)), MeshFormat::kStl});
  seeds.push_back({"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n" +
                       std::string(36, '\0') + std::string("\x03\x00\x00\x00\x00\x01\x00\x00\x00\x02\x00\x00\x00", 13),
                   MeshFormat::kPly});
  int ok = 0, errors = 0;
  for (std::size_t s = 0; s < seeds.size(); ++s) {
    const auto& [bytes, fmt] = seeds[s];
    for (uint64_t k = 0; k < 300; ++k) {
      std::string b = bytes;
      if (k % 2 == 0) {
        b.resize(RandomBelow(static_cast<uint32_t>(b.size()), 77 + s, k));
      } else {
        for (int j = 0; j < 4; ++j)
          b[RandomBelow(static_cast<uint32_t>(b.size()), 78 + s, k, static_cast<uint64_t>(j))] =
              static_cast<char>(RandomBelow(256, 79 + s, k, static_cast<uint64_t>(j)));
      }
      try {
        const TriangleMesh m = ParseMesh(b, fmt);
        for (const auto& t : m.triangles)
          for (uint32_t i : t) ASSERT_LT(i, m.num_vertices());
        ++ok;
      } catch (const Error&) {
        ++errors;
      }
    }
  }
  EXPECT_GT(errors, 100);
  EXPECT_GT(ok, 10);
}

}  // namespace
}  // namespace tongs
