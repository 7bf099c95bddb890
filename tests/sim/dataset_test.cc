// Dataset shards: write, mark complete, read back byte for byte; resumability markers; manifest.
#include "sim/dataset.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "geometry/error.h"
#include "geometry/random.h"

namespace tongs {
namespace {
namespace fs = std::filesystem;

std::string TempDir(const char* name) {
  const fs::path p = fs::temp_directory_path() / (std::string("tongs_dataset_") + name + "_" +
                                                  std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  fs::remove_all(p);
  return p.string();
}

std::vector<uint8_t> TestImage(uint64_t seed) {
  std::vector<uint8_t> img(kDatasetImageBytes);
  for (std::size_t i = 0; i < img.size(); ++i) img[i] = static_cast<uint8_t>(RandomBelow(256, seed, i));
  return img;
}

ExampleMeta TestMeta(uint32_t i) {
  ExampleMeta m;
  m.scene_id = 100 + i;
  m.object_id = static_cast<int32_t>(i % 3) - 1;
  m.mode = static_cast<uint8_t>(i % 2);
  m.label = static_cast<uint8_t>(i % 3 == 0);
  m.flags = static_cast<uint8_t>(i & 0x1f);
  m.sample[0] = 0.1f * static_cast<float>(i);
  m.rotation[4] = -1.0f;
  m.width_m = 0.05f;
  m.candidate_index = i * 7;
  return m;
}

TEST(Dataset, RoundTripsImagesLabelsAndMeta) {
  const std::string dir = TempDir("roundtrip");
  ShardWriter w(dir, 3, 0xabcdefull);
  for (uint32_t i = 0; i < 5; ++i) w.Add(TestImage(i).data(), TestMeta(i));
  EXPECT_EQ(w.count(), 5u);
  EXPECT_EQ(w.positives(), 2u);  // i = 0, 3
  EXPECT_FALSE(ShardComplete(dir, 3, 0xabcdefull));  // no marker before Finish
  w.Finish("\"scenes\": [30, 40]");
  EXPECT_TRUE(ShardComplete(dir, 3, 0xabcdefull));
  EXPECT_FALSE(ShardComplete(dir, 3, 0xabcdeeull));  // another config must regenerate it
  EXPECT_FALSE(ShardComplete(dir, 2, 0xabcdefull));

  EXPECT_EQ(fs::file_size(ShardPath(dir, 3, "images")), 5 * 54000u);
  EXPECT_EQ(fs::file_size(ShardPath(dir, 3, "meta")), 5 * 96u);
  const ShardData d = ReadShard(dir, 3);
  ASSERT_EQ(d.count, 5u);
  for (uint32_t i = 0; i < 5; ++i) {
    EXPECT_EQ(0, std::memcmp(d.images.data() + i * kDatasetImageBytes, TestImage(i).data(), kDatasetImageBytes));
    const ExampleMeta m = TestMeta(i);
    EXPECT_EQ(0, std::memcmp(&d.meta[i], &m, sizeof m));
    EXPECT_EQ(d.labels[i], m.label);
  }
  fs::remove_all(dir);
}

TEST(Dataset, TruncatedShardIsIncompleteAndRejected) {
  const std::string dir = TempDir("trunc");
  {
    ShardWriter w(dir, 0, 7);
    for (uint32_t i = 0; i < 3; ++i) w.Add(TestImage(i).data(), TestMeta(i));
    w.Finish();
  }
  fs::resize_file(ShardPath(dir, 0, "images"), 2 * 54000 + 10);
  EXPECT_FALSE(ShardComplete(dir, 0, 7));
  EXPECT_THROW(ReadShard(dir, 0), Error);
  // A shard whose writer died before Finish has no marker.
  { ShardWriter w(dir, 1, 7); w.Add(TestImage(9).data(), TestMeta(9)); }
  EXPECT_FALSE(ShardComplete(dir, 1, 7));
  try {
    ReadShard(dir, 1);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("incomplete"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

TEST(Dataset, ManifestListsCompleteShardsWithTotals) {
  const std::string dir = TempDir("manifest");
  for (int k : {0, 2}) {
    ShardWriter w(dir, k, 1);
    for (uint32_t i = 0; i < static_cast<uint32_t>(k + 1); ++i) w.Add(TestImage(i).data(), TestMeta(i));
    w.Finish();
  }
  const DatasetSummary s = WriteManifest(dir, 3, "\"seed\": 5, \"note\": " + JsonQuote("a \"q\"\n"));
  EXPECT_EQ(s.complete_shards, (std::vector<int>{0, 2}));
  EXPECT_EQ(s.count, 4u);
  EXPECT_EQ(s.positives, 2u);  // shard 0: i=0; shard 2: i=0
  std::ifstream f(fs::path(dir) / "manifest.json");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string text = ss.str();
  EXPECT_NE(text.find("\"complete\": false"), std::string::npos);
  EXPECT_NE(text.find("\"count\": 4"), std::string::npos);
  EXPECT_NE(text.find("\"note\": \"a \\\"q\\\"\\n\""), std::string::npos) << text;
  EXPECT_NE(text.find("shard_00002"), std::string::npos);
  fs::remove_all(dir);
}

TEST(Dataset, RejectsBadLabel) {
  const std::string dir = TempDir("badlabel");
  ShardWriter w(dir, 0, 1);
  ExampleMeta m;
  m.label = 2;
  EXPECT_THROW(w.Add(TestImage(0).data(), m), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tongs
