// Weight files: the own format round-trips, and every kind of damage is a clear tongs::Error.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "conformance_data.h"
#include "geometry/error.h"
#include "nn/lenet.h"

namespace tongs {
namespace {

// Small deterministic weights with the right shapes (fast; no shared data needed).
LeNetWeights Synthetic() {
  LeNetWeights w;
  auto fill = [](std::vector<float>& v, std::size_t n, float scale) {
    v.resize(n);
    for (std::size_t i = 0; i < n; ++i) v[i] = scale * static_cast<float>(static_cast<int>((i * 2654435761u) % 2001) - 1000) / 1000.0f;
  };
  fill(w.conv1_w, 7500, 0.1f);
  fill(w.conv1_b, 20, 0.5f);
  fill(w.conv2_w, 25000, 0.05f);
  fill(w.conv2_b, 50, 0.5f);
  fill(w.ip1_w, 3600000, 0.01f);
  fill(w.ip1_b, 500, 0.1f);
  fill(w.ip2_w, 1000, 0.1f);
  fill(w.ip2_b, 2, 0.05f);
  return w;
}

std::string ErrorOf(std::span<const uint8_t> bytes) {
  try {
    ParseWeights(bytes, "test.tnw");
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
    return e.what();
  }
  return "";
}

void PutU32(std::vector<uint8_t>& b, std::size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = static_cast<uint8_t>(v >> (8 * i));
}

// FNV-1a 64 over bytes [0, size - 8), stored in the last 8 bytes (re-seal after an edit, so the
// test reaches the check behind the checksum).
void Reseal(std::vector<uint8_t>& b) {
  uint64_t h = 1469598103934665603ull;
  for (std::size_t i = 0; i + 8 < b.size(); ++i) {
    h ^= b[i];
    h *= 1099511628211ull;
  }
  for (int i = 0; i < 8; ++i) b[b.size() - 8 + i] = static_cast<uint8_t>(h >> (8 * i));
}

TEST(WeightFile, RoundTripsBitExactInMemoryAndOnDisk) {
  const LeNetWeights w = Synthetic();
  const std::vector<uint8_t> bytes = SerializeWeights(w);
  const LeNetWeights r = ParseWeights(bytes, "mem");
  EXPECT_EQ(r.conv1_w, w.conv1_w);
  EXPECT_EQ(r.conv2_b, w.conv2_b);
  EXPECT_EQ(r.ip1_w, w.ip1_w);
  EXPECT_EQ(r.ip2_b, w.ip2_b);
  const std::string path = (std::filesystem::temp_directory_path() / "tongs_nn_roundtrip.tnw").string();
  SaveWeightFile(w, path);
  const LeNetWeights d = LoadWeightFile(path);
  std::filesystem::remove(path);
  EXPECT_EQ(d.ip1_w, w.ip1_w);
  EXPECT_EQ(d.conv1_b, w.conv1_b);
}

TEST(WeightFile, GpdParamsExportedToOwnFormatScoreIdentically) {
  const auto& c = test::Conformance::Get();
  const LeNet a(c.weights);
  const LeNet b(ParseWeights(SerializeWeights(c.weights), "mem"));
  float sa[4], sb[4];
  LeNetWorkspace ws;
  ForwardBatch(a, c.images.data.data(), 4, ImageBatch::kStride, sa, nullptr, ws, SerialExecutor());
  ForwardBatch(b, c.images.data.data(), 4, ImageBatch::kStride, sb, nullptr, ws, SerialExecutor());
  EXPECT_EQ(0, std::memcmp(sa, sb, sizeof(sa)));
}

TEST(WeightFile, DamageIsAClearError) {
  const std::vector<uint8_t> good = SerializeWeights(Synthetic());
  ASSERT_EQ(ErrorOf(good), "");

  std::vector<uint8_t> b = good;
  b[0] = 'X';
  EXPECT_NE(ErrorOf(b).find("bad magic"), std::string::npos) << ErrorOf(b);

  b = good;
  PutU32(b, 8, 7);
  EXPECT_NE(ErrorOf(b).find("unsupported version 7"), std::string::npos) << ErrorOf(b);

  b = good;
  PutU32(b, 16 + 16 + 4, 21);  // conv1.weight dims[0]: 20 -> 21
  Reseal(b);
  EXPECT_NE(ErrorOf(b).find("shape [21,15,5,5]"), std::string::npos) << ErrorOf(b);

  b = good;
  b[16] = 'x';  // first tensor name
  EXPECT_NE(ErrorOf(b).find("expected"), std::string::npos) << ErrorOf(b);

  b = good;
  b[good.size() / 2] ^= 0x01;  // one flipped bit in the data
  EXPECT_NE(ErrorOf(b).find("checksum mismatch"), std::string::npos) << ErrorOf(b);

  for (std::size_t len : {std::size_t{0}, std::size_t{10}, std::size_t{100}, good.size() - 1}) {
    const std::string e = ErrorOf(std::span<const uint8_t>(good.data(), len));
    EXPECT_NE(e.find("truncated"), std::string::npos) << len << ": " << e;
    EXPECT_NE(e.find("test.tnw"), std::string::npos) << e;
  }

  b = good;
  b.push_back(0);
  EXPECT_NE(ErrorOf(b).find("trailing"), std::string::npos) << ErrorOf(b);

  // A NaN weight behind a valid checksum.
  LeNetWeights w = Synthetic();
  b = SerializeWeights(w);
  const uint32_t nan_bits = 0x7fc00000u;
  PutU32(b, 16 + 8 * 36, nan_bits);  // first value of conv1.weight
  Reseal(b);
  EXPECT_NE(ErrorOf(b).find("not finite"), std::string::npos) << ErrorOf(b);
}

TEST(WeightFile, MissingFilesAndWrongSizesNameTheFile) {
  try {
    LoadWeightFile("/nonexistent/dir/w.tnw");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/w.tnw"), std::string::npos);
  }
  const std::string dir = test::MakeGpdParamsDir();
  {
    std::ofstream f(dir + "/conv2_biases.bin", std::ios::binary | std::ios::trunc);
    f.write("abcd", 4);
  }
  try {
    LoadGpdParams(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInput);
    EXPECT_NE(std::string(e.what()).find("conv2_biases.bin' has 4 bytes, expected 200"), std::string::npos)
        << e.what();
  }
  test::MakeGpdParamsDir();  // restores every file
  std::filesystem::remove(dir + "/ip1_weights.bin");
  try {
    LoadGpdParams(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ip1_weights.bin"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(LeNetConfig, DefaultsToFp32AndRejectsUnknownPrecision) {
  LeNetConfig c;
  EXPECT_EQ(c.precision, Precision::kFp32);
  c.Validate("scorer.");
  c.precision = static_cast<Precision>(7);
  try {
    c.Validate("scorer.");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scorer.precision"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace tongs
