// GPD conformance fixture shared by the nn tests (../shared/reference/gpd/conformance/README.md).
//
// The 7 real GPD parameter files are read from ../shared/reference/gpd/lenet15; the missing
// ip1_weights.bin is regenerated here from its documented xorshift definition (never committed).
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "kernels/image_batch.h"
#include "nn/lenet.h"
#include "npy.h"

namespace tongs::test {

inline std::string ConformanceDir() { return std::string(TONGS_SHARED_DIR) + "/reference/gpd/conformance"; }
inline std::string Lenet15Dir() { return std::string(TONGS_SHARED_DIR) + "/reference/gpd/lenet15"; }

/// conformance/README.md: 32-bit xorshift from 0x2545F491, value_k = ((int32)(s >> 9) - 2^22) * 2^-29.
inline std::vector<float> SubstituteIp1Weights() {
  std::vector<float> v(3600000);
  uint32_t s = 0x2545F491u;
  for (float& x : v) {
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    x = static_cast<float>(static_cast<int32_t>(s >> 9) - 4194304) * 0x1p-29f;
  }
  return v;
}

/// A GPD params directory (7 real files + the substitute ip1) in a temp folder.
inline std::string MakeGpdParamsDir() {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("tongs_nn_params_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const char* f : {"conv1_weights.bin", "conv1_biases.bin", "conv2_weights.bin", "conv2_biases.bin",
                        "ip1_biases.bin", "ip2_weights.bin", "ip2_biases.bin"})
    fs::copy_file(fs::path(Lenet15Dir()) / f, dir / f, fs::copy_options::overwrite_existing);
  const std::vector<float> ip1 = SubstituteIp1Weights();
  std::ofstream out(dir / "ip1_weights.bin", std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(ip1.data()), static_cast<std::streamsize>(ip1.size() * 4));
  return dir.string();
}

struct Conformance {
  LeNetWeights weights;
  ImageBatch images;             // 64 images, CHW
  std::vector<float> scores;     // (64)
  std::vector<float> logits;     // (64, 2)
  std::vector<float> pool2;      // (64, 7200)
  std::vector<float> conv1, pool1, conv2;  // image 0
  std::size_t n = 0;

  static const Conformance& Get() {
    static const Conformance c = Load();
    return c;
  }

 private:
  static Conformance Load() {
    Conformance c;
    const std::string dir = MakeGpdParamsDir();
    c.weights = LoadGpdParams(dir);
    std::filesystem::remove_all(dir);
    const std::string cd = ConformanceDir();
    const NpyArray img = ReadNpy(cd + "/images.npy");  // (M, 60, 60, 15) HWC uint8
    c.n = img.shape.at(0);
    c.images.Reserve(c.n);
    c.images.size = c.n;
    for (std::size_t i = 0; i < c.n; ++i)
      for (int r = 0; r < 60; ++r)
        for (int q = 0; q < 60; ++q)
          for (int ch = 0; ch < 15; ++ch)
            c.images.at(i, ch, r, q) = img.bytes[((i * 60 + r) * 60 + q) * 15 + ch];
    c.scores = ReadNpy(cd + "/scores.npy").As<float>();
    c.logits = ReadNpy(cd + "/logits.npy").As<float>();
    c.pool2 = ReadNpy(cd + "/pool2_features.npy").As<float>();
    c.conv1 = ReadNpy(cd + "/img0_conv1.npy").As<float>();
    c.pool1 = ReadNpy(cd + "/img0_pool1.npy").As<float>();
    c.conv2 = ReadNpy(cd + "/img0_conv2.npy").As<float>();
    return c;
  }
};

inline float MaxAbs(const std::vector<float>& v) {
  float m = 0;
  for (float x : v) m = std::max(m, std::fabs(x));
  return m;
}

}  // namespace tongs::test
