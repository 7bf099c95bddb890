// Minimal NumPy .npy (format 1.0/2.0, C order, little-endian) reader for the encoder tests.
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace tongs::test {

struct Npy {
  std::string descr;           // e.g. "<f4", "<f8", "<i4", "|u1"
  std::vector<std::size_t> shape;
  std::vector<char> bytes;

  std::size_t count() const {
    std::size_t n = 1;
    for (std::size_t s : shape) n *= s;
    return n;
  }
  template <class T>
  std::vector<T> as() const {
    const std::size_t n = count();
    std::vector<T> out(n);
    if (descr == "<f4") Convert<float>(out);
    else if (descr == "<f8") Convert<double>(out);
    else if (descr == "<i4") Convert<int32_t>(out);
    else if (descr == "<i8") Convert<int64_t>(out);
    else if (descr == "|u1" || descr == "<u1") Convert<uint8_t>(out);
    else throw std::runtime_error("npy: unsupported dtype " + descr);
    return out;
  }

 private:
  template <class S, class T>
  void Convert(std::vector<T>& out) const {
    if (bytes.size() < out.size() * sizeof(S)) throw std::runtime_error("npy: truncated data");
    for (std::size_t i = 0; i < out.size(); ++i) {
      S v;
      std::memcpy(&v, bytes.data() + i * sizeof(S), sizeof(S));
      out[i] = static_cast<T>(v);
    }
  }
};

inline Npy LoadNpy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("npy: cannot open " + path);
  char magic[8];
  f.read(magic, 8);
  if (!f || std::memcmp(magic, "\x93NUMPY", 6) != 0) throw std::runtime_error("npy: bad magic in " + path);
  std::size_t hlen = 0;
  if (magic[6] == 1) {
    unsigned char b[2];
    f.read(reinterpret_cast<char*>(b), 2);
    hlen = b[0] | (b[1] << 8);
  } else {
    unsigned char b[4];
    f.read(reinterpret_cast<char*>(b), 4);
    hlen = b[0] | (b[1] << 8) | (b[2] << 16) | (static_cast<std::size_t>(b[3]) << 24);
  }
  std::string header(hlen, '\0');
  f.read(header.data(), static_cast<std::streamsize>(hlen));
  Npy npy;
  auto field = [&](const std::string& key) {
    const auto k = header.find("'" + key + "'");
    if (k == std::string::npos) throw std::runtime_error("npy: no " + key + " in " + path);
    return header.find(':', k) + 1;
  };
  {
    std::size_t p = header.find('\'', field("descr"));
    npy.descr = header.substr(p + 1, header.find('\'', p + 1) - p - 1);
  }
  if (header.find("True", field("fortran_order")) < header.find(',', field("fortran_order")))
    throw std::runtime_error("npy: fortran order unsupported");
  {
    std::size_t p = header.find('(', field("shape")) + 1, e = header.find(')', p);
    std::string s = header.substr(p, e - p);
    std::size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && (s[i] == ' ' || s[i] == ',')) ++i;
      if (i >= s.size()) break;
      npy.shape.push_back(std::stoull(s.substr(i)));
      while (i < s.size() && s[i] != ',') ++i;
    }
  }
  f.seekg(0, std::ios::end);
  const auto end = f.tellg();
  const auto start = static_cast<std::streamoff>(8 + (magic[6] == 1 ? 2 : 4) + hlen);
  npy.bytes.resize(static_cast<std::size_t>(end - start));
  f.seekg(start);
  f.read(npy.bytes.data(), static_cast<std::streamsize>(npy.bytes.size()));
  return npy;
}

}  // namespace tongs::test

// ------------------------------------------------------------------------------------------
// GPD conformance vectors (../shared/reference/gpd/conformance) as encoder inputs.
// ------------------------------------------------------------------------------------------
#include "geometry/cloud.h"
#include "kernels/image_encoder.h"

namespace tongs::test {

struct EncoderConformance {
  Cloud cloud;
  std::vector<uint32_t> nn_offsets, nn_indices, shadow_offsets;
  std::vector<double> shadow_xyz;
  std::vector<HandPose> poses;
  std::vector<uint8_t> images_hwc;  // (M, 60, 60, 15)
  std::size_t hands = 0;

  EncoderInputs inputs() const {
    EncoderInputs in;
    in.cloud = cloud.view();
    in.neighbours = {nn_offsets, nn_indices};
    in.viewpoint = Vec3::Zero();  // GPD's cloud is in the camera frame, camera at the origin
    in.shadow_points = {shadow_offsets, shadow_xyz};
    return in;
  }
  /// GPD's byte of (hand, channel, row, col).
  uint8_t gpd(std::size_t i, int c, int r, int col) const {
    return images_hwc[((i * 60 + r) * 60 + col) * 15 + c];
  }
};

inline EncoderConformance LoadEncoderConformance(const std::string& dir) {
  EncoderConformance d;
  const auto pts = LoadNpy(dir + "/cloud_points.npy").as<float>();
  const auto nrm = LoadNpy(dir + "/cloud_normals.npy").as<double>();
  const std::size_t n = pts.size() / 3;
  d.cloud.Resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    d.cloud.x[i] = pts[3 * i];
    d.cloud.y[i] = pts[3 * i + 1];
    d.cloud.z[i] = pts[3 * i + 2];
    d.cloud.nx[i] = static_cast<float>(nrm[3 * i]);  // GPD's normals are float32 values held in double
    d.cloud.ny[i] = static_cast<float>(nrm[3 * i + 1]);
    d.cloud.nz[i] = static_cast<float>(nrm[3 * i + 2]);
  }
  d.cloud.set_has_normals(true);
  for (int v : LoadNpy(dir + "/nn_offsets.npy").as<int32_t>()) d.nn_offsets.push_back(static_cast<uint32_t>(v));
  for (int v : LoadNpy(dir + "/nn_indices.npy").as<int32_t>()) d.nn_indices.push_back(static_cast<uint32_t>(v));
  for (int v : LoadNpy(dir + "/shadow_offsets.npy").as<int32_t>()) d.shadow_offsets.push_back(static_cast<uint32_t>(v));
  d.shadow_xyz = LoadNpy(dir + "/shadow_points.npy").as<double>();
  const auto R = LoadNpy(dir + "/hand_rotation.npy").as<double>();
  const auto s = LoadNpy(dir + "/hand_sample.npy").as<double>();
  const auto btc = LoadNpy(dir + "/hand_bottom_top_center.npy").as<double>();
  const auto blk = LoadNpy(dir + "/hand_nn_block.npy").as<int32_t>();
  d.hands = blk.size();
  for (std::size_t i = 0; i < d.hands; ++i) {
    HandPose p;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) p.R(r, c) = R[i * 9 + r * 3 + c];
    p.sample = Vec3(s[3 * i], s[3 * i + 1], s[3 * i + 2]);
    p.bottom_m = btc[3 * i];
    p.center_m = btc[3 * i + 2];
    p.sample_index = static_cast<uint32_t>(blk[i]);
    d.poses.push_back(p);
  }
  d.images_hwc = LoadNpy(dir + "/images.npy").as<uint8_t>();
  return d;
}

}  // namespace tongs::test
