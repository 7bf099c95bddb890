// Weight files: GPD's headerless params directory and the project's own checksummed format.
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>

#include "geometry/error.h"
#include "nn/lenet.h"

namespace tongs {
namespace {

struct TensorSpec {
  const char* name;       // own-format tensor name
  const char* gpd_file;   // GPD params file
  int rank;
  uint32_t dims[4];
  std::vector<float> LeNetWeights::*member;
};

// The fixed tensor table of LeNet-15. Shapes are in the storage order of the float data:
// ip1 is stored as [7200][500] (feature-major), which is GPD's column-major 500x7200 layout.
const TensorSpec kTensors[] = {
    {"conv1.weight", "conv1_weights.bin", 4, {20, 15, 5, 5}, &LeNetWeights::conv1_w},
    {"conv1.bias", "conv1_biases.bin", 1, {20, 0, 0, 0}, &LeNetWeights::conv1_b},
    {"conv2.weight", "conv2_weights.bin", 4, {50, 20, 5, 5}, &LeNetWeights::conv2_w},
    {"conv2.bias", "conv2_biases.bin", 1, {50, 0, 0, 0}, &LeNetWeights::conv2_b},
    {"ip1.weight", "ip1_weights.bin", 2, {7200, 500, 0, 0}, &LeNetWeights::ip1_w},
    {"ip1.bias", "ip1_biases.bin", 1, {500, 0, 0, 0}, &LeNetWeights::ip1_b},
    {"ip2.weight", "ip2_weights.bin", 2, {500, 2, 0, 0}, &LeNetWeights::ip2_w},
    {"ip2.bias", "ip2_biases.bin", 1, {2, 0, 0, 0}, &LeNetWeights::ip2_b},
};
constexpr uint32_t kNumTensors = sizeof(kTensors) / sizeof(kTensors[0]);

std::size_t Count(const TensorSpec& t) {
  std::size_t n = 1;
  for (int i = 0; i < t.rank; ++i) n *= t.dims[i];
  return n;
}

// Own format constants (nn/README.md).
constexpr char kMagic[8] = {'T', 'O', 'N', 'G', 'S', 'N', 'N', '\0'};
constexpr uint32_t kVersion = 1;
constexpr std::size_t kNameBytes = 16;
constexpr std::size_t kHeaderBytes = 8 + 4 + 4;                          // magic, version, count
constexpr std::size_t kEntryBytes = kNameBytes + 4 + 4 * 4;              // name, rank, dims[4]
constexpr std::size_t kChecksumBytes = 8;

uint64_t Fnv1a64(const uint8_t* p, std::size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

// Little-endian put/get (the format is little-endian on every host).
void PutU32(std::vector<uint8_t>& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void PutU64(std::vector<uint8_t>& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
}
uint32_t GetU32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p[i]) << (8 * i);
  return v;
}
uint64_t GetU64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
  return v;
}
void PutF32(std::vector<uint8_t>& out, float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  PutU32(out, u);
}
float GetF32(const uint8_t* p) {
  const uint32_t u = GetU32(p);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

std::string ShapeString(const uint32_t* dims, uint32_t rank) {
  std::string s = "[";
  for (uint32_t i = 0; i < rank && i < 4; ++i) {
    if (i) s.push_back(',');
    s.append(std::to_string(dims[i]));
  }
  s.push_back(']');
  return s;
}

Expected<std::vector<uint8_t>> ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return IoError("cannot open '", path, "'");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) return IoError("read error in '", path, "'");
  return bytes;
}

}  // namespace

void LeNetConfig::Validate(std::string_view prefix) const {
  TONGS_CHECK(EnumName(kPrecisionNames, precision) != "?", prefix, "precision has an unknown value ",
              static_cast<int>(precision));
}

void LeNetWeights::Validate() const {
  for (const TensorSpec& t : kTensors) {
    const std::vector<float>& v = this->*t.member;
    TONGS_CHECK(v.size() == Count(t), "LeNet weights: ", t.name, " has ", v.size(),
                " values, expected ", Count(t));
    for (std::size_t i = 0; i < v.size(); ++i)
      TONGS_CHECK(std::isfinite(v[i]), "LeNet weights: ", t.name, "[", i, "] is not finite (", v[i], ")");
  }
}

LeNetWeights LoadGpdParams(const std::string& dir) {
  LeNetWeights w;
  for (const TensorSpec& t : kTensors) {
    const std::string path = dir + "/" + t.gpd_file;
    auto bytes = ReadFile(path);
    if (!bytes) throw bytes.error();
    const std::size_t expect = Count(t) * 4;
    if (bytes->size() != expect)
      throw InvalidInput("GPD params file '", path, "' has ", bytes->size(), " bytes, expected ",
                         expect, " (", Count(t), " float32 for ", t.name, ")");
    std::vector<float>& v = w.*t.member;
    v.resize(Count(t));
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = GetF32(bytes->data() + 4 * i);
  }
  try {
    w.Validate();
  } catch (const Error& e) {
    throw InvalidInput("GPD params '", dir, "': ", e.what());
  }
  return w;
}

std::vector<uint8_t> SerializeWeights(const LeNetWeights& weights) {
  weights.Validate();
  std::vector<uint8_t> out;
  std::size_t total = kHeaderBytes + kNumTensors * kEntryBytes + kChecksumBytes;
  for (const TensorSpec& t : kTensors) total += Count(t) * 4;
  out.reserve(total);
  out.insert(out.end(), kMagic, kMagic + 8);
  PutU32(out, kVersion);
  PutU32(out, kNumTensors);
  for (const TensorSpec& t : kTensors) {
    char name[kNameBytes] = {};
    std::strncpy(name, t.name, kNameBytes - 1);
    out.insert(out.end(), name, name + kNameBytes);
    PutU32(out, static_cast<uint32_t>(t.rank));
    for (int i = 0; i < 4; ++i) PutU32(out, t.dims[i]);
  }
  for (const TensorSpec& t : kTensors)
    for (float f : weights.*t.member) PutF32(out, f);
  PutU64(out, Fnv1a64(out.data(), out.size()));
  return out;
}

LeNetWeights ParseWeights(std::span<const uint8_t> bytes, std::string_view name) {
  const std::string file(name);
  auto fail = [&](auto&&... msg) { return InvalidInput("weight file '", file, "': ", msg...); };
  if (bytes.size() < kHeaderBytes) throw fail("truncated header (", bytes.size(), " bytes)");
  if (std::memcmp(bytes.data(), kMagic, 8) != 0) throw fail("bad magic (not a tongs weight file)");
  const uint32_t version = GetU32(bytes.data() + 8);
  if (version != kVersion) throw fail("unsupported version ", version, " (this build reads ", kVersion, ")");
  const uint32_t count = GetU32(bytes.data() + 12);
  if (count != kNumTensors) throw fail("has ", count, " tensors, LeNet-15 needs ", kNumTensors);
  std::size_t pos = kHeaderBytes;
  if (bytes.size() < pos + kNumTensors * kEntryBytes) throw fail("truncated tensor table");
  std::size_t data_bytes = 0;
  for (const TensorSpec& t : kTensors) {
    const uint8_t* e = bytes.data() + pos;
    char got_name[kNameBytes + 1] = {};
    std::memcpy(got_name, e, kNameBytes);
    if (std::strncmp(got_name, t.name, kNameBytes) != 0)
      throw fail("tensor '", got_name, "' where '", t.name, "' was expected");
    const uint32_t rank = GetU32(e + kNameBytes);
    uint32_t dims[4];
    for (int i = 0; i < 4; ++i) dims[i] = GetU32(e + kNameBytes + 4 + 4 * i);
    bool same = rank == static_cast<uint32_t>(t.rank);
    for (int i = 0; i < 4 && same; ++i) same = dims[i] == t.dims[i];
    if (!same)
      throw fail("tensor '", t.name, "' has shape ", ShapeString(dims, rank), ", expected ",
                 ShapeString(t.dims, static_cast<uint32_t>(t.rank)));
    data_bytes += Count(t) * 4;
    pos += kEntryBytes;
  }
  const std::size_t expect = pos + data_bytes + kChecksumBytes;
  if (bytes.size() < expect) throw fail("truncated: ", bytes.size(), " bytes, expected ", expect);
  if (bytes.size() > expect) throw fail(bytes.size() - expect, " trailing bytes after the checksum");
  const uint64_t stored = GetU64(bytes.data() + expect - kChecksumBytes);
  const uint64_t actual = Fnv1a64(bytes.data(), expect - kChecksumBytes);
  if (stored != actual) throw fail("checksum mismatch (file corrupted)");
  LeNetWeights w;
  for (const TensorSpec& t : kTensors) {
    std::vector<float>& v = w.*t.member;
    v.resize(Count(t));
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = GetF32(bytes.data() + pos + 4 * i);
    pos += v.size() * 4;
  }
  try {
    w.Validate();
  } catch (const Error& e) {
    throw fail(e.what());
  }
  return w;
}

LeNetWeights LoadWeightFile(const std::string& path) {
  auto bytes = ReadFile(path);
  if (!bytes) throw bytes.error();
  return ParseWeights(*bytes, path);
}

void SaveWeightFile(const LeNetWeights& weights, const std::string& path) {
  const std::vector<uint8_t> bytes = SerializeWeights(weights);
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw IoError("cannot create weight file '", path, "'");
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  f.close();
  if (!f) throw IoError("write error on weight file '", path, "'");
}

}  // namespace tongs
