// Sharded training-set files (format in sim/dataset.h and docs/training.md).
#include "sim/dataset.h"

#include <bit>
#include <cerrno>
#include <cinttypes>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "geometry/error.h"

namespace tongs {
namespace fs = std::filesystem;

namespace {

std::FILE* OpenOrThrow(const std::string& path, const char* mode) {
  std::FILE* f = std::fopen(path.c_str(), mode);
  if (!f) throw IoError("cannot open '", path, "' (", std::strerror(errno), ")");
  return f;
}

void WriteOrThrow(std::FILE* f, const void* p, std::size_t n, const std::string& what) {
  if (n && std::fwrite(p, 1, n, f) != n) throw IoError("write error on '", what, "'");
}

std::string ReadText(const std::string& path) {
  std::ifstream f(path);
  if (!f) return {};
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The value of an unsigned member "key": 123 in hand-written marker JSON (our own files only).
bool FindUnsigned(const std::string& text, const std::string& key, uint64_t* out) {
  const std::string pat = "\"" + key + "\": ";
  const std::size_t p = text.find(pat);
  if (p == std::string::npos) return false;
  uint64_t v = 0;
  std::size_t i = p + pat.size();
  if (i >= text.size() || text[i] < '0' || text[i] > '9') return false;
  for (; i < text.size() && text[i] >= '0' && text[i] <= '9'; ++i) v = v * 10 + static_cast<uint64_t>(text[i] - '0');
  *out = v;
  return true;
}

std::string HashString(uint64_t h) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%016" PRIx64, h);
  return buf;
}

uint64_t FileSize(const std::string& path) {
  std::error_code ec;
  const auto n = fs::file_size(path, ec);
  return ec ? UINT64_MAX : static_cast<uint64_t>(n);
}

void WriteAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::trunc);
    if (!f) throw IoError("cannot create '", tmp, "'");
    f << text;
    f.close();
    if (!f) throw IoError("write error on '", tmp, "'");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw IoError("cannot rename '", tmp, "' to '", path, "': ", ec.message());
}

}  // namespace

std::string ShardPath(const std::string& dir, int shard, const char* suffix) {
  char name[64];
  std::snprintf(name, sizeof name, "shard_%05d.%s", shard, suffix);
  return (fs::path(dir) / name).string();
}

uint64_t Fnv1a64(const std::string& bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::string JsonQuote(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out + "\"";
}

ShardWriter::ShardWriter(std::string dir, int shard, uint64_t config_hash)
    : dir_(std::move(dir)), shard_(shard), config_hash_(config_hash) {
  TONGS_CHECK(shard >= 0, "ShardWriter: shard must be >= 0, got ", shard);
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw IoError("cannot create dataset directory '", dir_, "': ", ec.message());
  fs::remove(ShardPath(dir_, shard_, "json"), ec);  // incomplete from here on
  images_ = OpenOrThrow(ShardPath(dir_, shard_, "images"), "wb");
  labels_ = OpenOrThrow(ShardPath(dir_, shard_, "labels"), "wb");
  meta_ = OpenOrThrow(ShardPath(dir_, shard_, "meta"), "wb");
}

ShardWriter::~ShardWriter() {
  for (std::FILE* f : {images_, labels_, meta_})
    if (f) std::fclose(f);
}

void ShardWriter::Add(const uint8_t* image_chw, const ExampleMeta& meta) {
  TONGS_CHECK(images_ != nullptr, "ShardWriter::Add after Finish (shard ", shard_, ")");
  TONGS_CHECK(meta.label <= 1, "ShardWriter::Add: label must be 0 or 1, got ", int(meta.label));
  WriteOrThrow(images_, image_chw, kDatasetImageBytes, ShardPath(dir_, shard_, "images"));
  WriteOrThrow(labels_, &meta.label, 1, ShardPath(dir_, shard_, "labels"));
  // The record is written field by field in declaration order: the struct has no padding
  // (static_assert in the header) and every supported host is little-endian.
  static_assert(std::endian::native == std::endian::little, "dataset files are little-endian");
  WriteOrThrow(meta_, &meta, sizeof meta, ShardPath(dir_, shard_, "meta"));
  ++count_;
  positives_ += meta.label;
}

void ShardWriter::Finish(const std::string& extra) {
  TONGS_CHECK(images_ != nullptr, "ShardWriter::Finish called twice (shard ", shard_, ")");
  for (std::FILE** f : {&images_, &labels_, &meta_}) {
    const bool ok = std::fflush(*f) == 0;
    const bool closed = std::fclose(*f) == 0;
    *f = nullptr;
    if (!ok || !closed) throw IoError("write error while closing shard ", shard_, " in '", dir_, "'");
  }
  std::ostringstream j;
  j << "{\n  \"version\": " << kDatasetVersion << ",\n  \"shard\": " << shard_
    << ",\n  \"config_hash\": \"" << HashString(config_hash_) << "\",\n  \"count\": " << count_
    << ",\n  \"positives\": " << positives_ << ",\n  \"negatives\": " << (count_ - positives_);
  if (!extra.empty()) j << ",\n  " << extra;
  j << "\n}\n";
  WriteAtomically(ShardPath(dir_, shard_, "json"), j.str());
}

bool ShardComplete(const std::string& dir, int shard, uint64_t config_hash) {
  const std::string text = ReadText(ShardPath(dir, shard, "json"));
  if (text.empty()) return false;
  if (text.find("\"config_hash\": \"" + HashString(config_hash) + "\"") == std::string::npos) return false;
  uint64_t count = 0;
  if (!FindUnsigned(text, "count", &count)) return false;
  return FileSize(ShardPath(dir, shard, "images")) == count * kDatasetImageBytes &&
         FileSize(ShardPath(dir, shard, "labels")) == count &&
         FileSize(ShardPath(dir, shard, "meta")) == count * sizeof(ExampleMeta);
}

ShardData ReadShard(const std::string& dir, int shard) {
  const std::string marker = ShardPath(dir, shard, "json");
  const std::string text = ReadText(marker);
  if (text.empty()) throw IoError("shard ", shard, " of '", dir, "' is incomplete (no marker '", marker, "')");
  uint64_t count = 0;
  if (!FindUnsigned(text, "count", &count)) throw InvalidInput("marker '", marker, "' has no count");
  ShardData d;
  d.count = count;
  auto read_all = [&](const char* suffix, std::size_t bytes, void* dst) {
    const std::string path = ShardPath(dir, shard, suffix);
    const uint64_t size = FileSize(path);
    if (size == UINT64_MAX) throw IoError("cannot read '", path, "'");
    if (size != bytes)
      throw InvalidInput("shard file '", path, "' has ", size, " bytes, the marker implies ", bytes);
    std::FILE* f = OpenOrThrow(path, "rb");
    const std::size_t got = bytes ? std::fread(dst, 1, bytes, f) : 0;
    std::fclose(f);
    if (got != bytes) throw IoError("short read on '", path, "'");
  };
  d.images.resize(count * kDatasetImageBytes);
  d.labels.resize(count);
  d.meta.resize(count);
  read_all("images", d.images.size(), d.images.data());
  read_all("labels", d.labels.size(), d.labels.data());
  read_all("meta", d.meta.size() * sizeof(ExampleMeta), d.meta.data());
  for (std::size_t i = 0; i < count; ++i)
    if (d.labels[i] != d.meta[i].label)
      throw InvalidInput("shard ", shard, " of '", dir, "': label file and meta disagree at example ", i);
  return d;
}

DatasetSummary SummariseDataset(const std::string& dir, int num_shards) {
  DatasetSummary s;
  s.num_shards = num_shards;
  for (int k = 0; k < num_shards; ++k) {
    const std::string text = ReadText(ShardPath(dir, k, "json"));
    uint64_t count = 0, pos = 0;
    if (text.empty() || !FindUnsigned(text, "count", &count) || !FindUnsigned(text, "positives", &pos)) continue;
    s.complete_shards.push_back(k);
    s.count += count;
    s.positives += pos;
  }
  return s;
}

DatasetSummary WriteManifest(const std::string& dir, int num_shards, const std::string& header) {
  DatasetSummary s = SummariseDataset(dir, num_shards);
  std::ostringstream j;
  j << "{\n  \"format\": \"tongs-grasp-dataset\",\n  \"version\": " << kDatasetVersion
    << ",\n  \"image_shape\": [15, 60, 60],\n  \"image_dtype\": \"uint8\",\n  \"meta_record_bytes\": "
    << sizeof(ExampleMeta) << ",\n  \"num_shards\": " << num_shards << ",\n  \"complete\": "
    << (static_cast<int>(s.complete_shards.size()) == num_shards ? "true" : "false")
    << ",\n  \"count\": " << s.count << ",\n  \"positives\": " << s.positives
    << ",\n  \"negatives\": " << (s.count - s.positives) << ",\n  \"shards\": [";
  for (std::size_t i = 0; i < s.complete_shards.size(); ++i) {
    const int k = s.complete_shards[i];
    const std::string text = ReadText(ShardPath(dir, k, "json"));
    uint64_t count = 0, pos = 0;
    FindUnsigned(text, "count", &count);
    FindUnsigned(text, "positives", &pos);
    char name[32];
    std::snprintf(name, sizeof name, "shard_%05d", k);
    j << (i ? ",\n" : "\n") << "    {\"shard\": " << k << ", \"name\": \"" << name << "\", \"count\": " << count
      << ", \"positives\": " << pos << "}";
  }
  j << (s.complete_shards.empty() ? "]" : "\n  ]");
  if (!header.empty()) j << ",\n  " << header;
  j << "\n}\n";
  WriteAtomically((fs::path(dir) / "manifest.json").string(), j.str());
  return s;
}

}  // namespace tongs
