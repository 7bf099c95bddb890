// Depth images: 16-bit PNG through OpenCV imgcodecs (only here), .npy by a small own parser.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <cstring>
#include <limits>
#include <string>

#include "geometry/error.h"
#include "geometry/io/cloud_io.h"
#include "geometry/io/io_internal.h"

namespace tongs {
namespace {

// Largest depth image accepted [pixels]: 8192 x 4096, far above any depth camera. Without a cap a
// 760 KB PNG declaring 20000 x 20000 pixels (zlib compresses zeros ~1000:1) made the reader
// allocate over 2 GB (found by fuzz/, target depth_png).
constexpr uint64_t kMaxDepthPixels = uint64_t{1} << 25;

uint32_t Be32(const char* p) {
  return (uint32_t{static_cast<unsigned char>(p[0])} << 24) | (uint32_t{static_cast<unsigned char>(p[1])} << 16) |
         (uint32_t{static_cast<unsigned char>(p[2])} << 8) | uint32_t{static_cast<unsigned char>(p[3])};
}

DepthImage ReadPng(const std::string& path, double scale_m) {
  const std::string bytes = io_detail::ReadFileBytes(path);  // clear error for missing/empty files
  // PNG only, and its size checked before decoding: imdecode sniffs every format OpenCV knows
  // (JPEG 2000, TIFF, ...), and a .png path should not reach those decoders. The IHDR chunk
  // (always first) holds width and height at bytes 16..23.
  static constexpr char kSignature[8] = {'\x89', 'P', 'N', 'G', '\r', '\n', '\x1a', '\n'};
  if (bytes.size() < 33 || bytes.compare(0, 8, kSignature, 8) != 0 || bytes.compare(12, 4, "IHDR") != 0)
    throw IoError(path, ": not a PNG file (missing PNG signature / IHDR)");
  const uint64_t w = Be32(bytes.data() + 16), h = Be32(bytes.data() + 20);
  if (w == 0 || h == 0 || w * h > kMaxDepthPixels)
    throw IoError(path, ": PNG of ", w, " x ", h, " pixels: depth images must have 1 to ", kMaxDepthPixels, " pixels");
  cv::Mat img;
  try {
    const cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
    img = cv::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    throw IoError(path, ": cannot decode PNG: ", e.what());
  }
  if (img.empty()) throw IoError(path, ": cannot decode image (corrupt, truncated or not a PNG)");
  if (img.type() != CV_16UC1)
    throw IoError(path, ": depth PNG must be 16-bit single channel, got OpenCV type ", img.type());
  DepthImage d;
  d.width = img.cols;
  d.height = img.rows;
  d.depth_m.resize(static_cast<std::size_t>(d.width) * static_cast<std::size_t>(d.height));
  for (int v = 0; v < d.height; ++v) {
    const uint16_t* row = img.ptr<uint16_t>(v);
    for (int u = 0; u < d.width; ++u)
      d.depth_m[static_cast<std::size_t>(v) * static_cast<std::size_t>(d.width) + static_cast<std::size_t>(u)] =
          static_cast<float>(row[u] * scale_m);
  }
  return d;
}

// NumPy .npy v1/v2/v3: magic, version, header length, a Python dict literal, C-order data.
DepthImage ReadNpy(const std::string& path) {
  const std::string b = io_detail::ReadFileBytes(path);
  auto fail = [&](const std::string& why) -> Error { return IoError(path, ": invalid .npy: ", why); };
  if (b.size() < 10 || b.compare(0, 6, "\x93NUMPY") != 0) throw fail("missing magic");
  const int major = static_cast<unsigned char>(b[6]);
  std::size_t hlen = 0, hstart = 0;
  if (major == 1) {
    hlen = static_cast<unsigned char>(b[8]) | (static_cast<std::size_t>(static_cast<unsigned char>(b[9])) << 8);
    hstart = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) throw fail("truncated header");
    for (int k = 0; k < 4; ++k) hlen |= static_cast<std::size_t>(static_cast<unsigned char>(b[8 + k])) << (8 * k);
    hstart = 12;
  } else {
    throw fail("unsupported version");
  }
  if (hlen > b.size() - hstart || hlen > (1u << 20)) throw fail("truncated header");
  const std::string h = b.substr(hstart, hlen);
  auto value_of = [&](const std::string& key) -> std::string {
    const auto k = h.find("'" + key + "'");
    if (k == std::string::npos) throw fail("no '" + key + "' in header");
    auto c = h.find(':', k);
    if (c == std::string::npos) throw fail("bad header");
    ++c;
    while (c < h.size() && h[c] == ' ') ++c;
    if (c >= h.size()) throw fail("bad header");
    std::size_t e = c;
    if (h[c] == '(') e = h.find(')', c);
    else if (h[c] == '\'') e = h.find('\'', c + 1);
    else e = h.find_first_of(",}", c) - 1;
    if (e == std::string::npos || e < c) throw fail("bad header");
    return h.substr(c, e - c + 1);
  };
  const std::string descr = value_of("descr");
  const std::string fortran = value_of("fortran_order");
  const std::string shape = value_of("shape");
  if (fortran.rfind("False", 0) != 0) throw fail("fortran_order arrays are not supported");
  int kind = 0;  // 1 f4, 2 f8, 3 u2
  if (descr == "'<f4'") kind = 1;
  else if (descr == "'<f8'") kind = 2;
  else if (descr == "'<u2'") kind = 3;
  else throw fail("dtype " + descr.substr(0, 16) + " (expected <f4 or <f8 metres, <u2 millimetres)");
  // shape "(H, W)"
  long long dims[3] = {0, 0, 0};
  int nd = 0;
  const char* s = shape.c_str() + 1;
  while (*s && *s != ')') {
    while (*s == ' ' || *s == ',') ++s;
    if (*s == ')' || !*s) break;
    char* end = nullptr;
    const long long v = std::strtoll(s, &end, 10);
    if (end == s || v < 0 || v > (1 << 20) || nd >= 3) throw fail("bad shape " + shape.substr(0, 32));
    dims[nd++] = v;
    s = end;
  }
  if (nd != 2 && !(nd == 3 && dims[2] == 1)) throw fail("depth must have shape (H, W), got " + shape.substr(0, 32));
  const std::size_t n = static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]);
  if (n > kMaxDepthPixels) throw fail("depth image of " + std::to_string(n) + " pixels exceeds the limit of " + std::to_string(kMaxDepthPixels));
  const std::size_t es = kind == 2 ? 8 : (kind == 1 ? 4 : 2);
  const std::size_t data = hstart + hlen;
  if (n * es > b.size() - data) throw IoError(path, ": truncated .npy: ", n * es, " data bytes needed, ", b.size() - data, " present");
  DepthImage d;
  d.height = static_cast<int>(dims[0]);
  d.width = static_cast<int>(dims[1]);
  d.depth_m.resize(n);
  const char* p = b.data() + data;
  for (std::size_t i = 0; i < n; ++i) {
    if (kind == 1) {
      float v;
      std::memcpy(&v, p + 4 * i, 4);
      d.depth_m[i] = v;
    } else if (kind == 2) {
      double v;
      std::memcpy(&v, p + 8 * i, 8);
      d.depth_m[i] = static_cast<float>(v);
    } else {
      uint16_t v;
      std::memcpy(&v, p + 2 * i, 2);
      d.depth_m[i] = static_cast<float>(v * 0.001);
    }
  }
  return d;
}

}  // namespace

DepthImage ReadDepthImage(const std::string& path, double png_depth_scale_m) {
  TONGS_CHECK(png_depth_scale_m > 0 && std::isfinite(png_depth_scale_m),
              "ReadDepthImage: png_depth_scale_m must be > 0, got ", png_depth_scale_m);
  const std::string e = io_detail::LowerExtension(path);
  if (e == ".png") return ReadPng(path, png_depth_scale_m);
  if (e == ".npy") return ReadNpy(path);
  throw InvalidInput(path, ": depth images are .png (16-bit mm) or .npy, got '", e, "'");
}

void WriteDepthImage(const DepthImage& d, const std::string& path, double png_depth_scale_m) {
  TONGS_CHECK(d.width >= 0 && d.height >= 0 &&
                  d.depth_m.size() == static_cast<std::size_t>(d.width) * static_cast<std::size_t>(d.height),
              "WriteDepthImage: depth_m has ", d.depth_m.size(), " values for ", d.width, "x", d.height);
  TONGS_CHECK(png_depth_scale_m > 0 && std::isfinite(png_depth_scale_m),
              "WriteDepthImage: png_depth_scale_m must be > 0, got ", png_depth_scale_m);
  const std::string e = io_detail::LowerExtension(path);
  if (e == ".png") {
    cv::Mat img(d.height, d.width, CV_16UC1);
    for (int v = 0; v < d.height; ++v)
      for (int u = 0; u < d.width; ++u) {
        const double z = d.at(u, v);
        const double c = std::isfinite(z) && z > 0 ? std::round(z / png_depth_scale_m) : 0.0;
        img.at<uint16_t>(v, u) = static_cast<uint16_t>(std::clamp(c, 0.0, 65535.0));
      }
    bool ok = false;
    try {
      ok = cv::imwrite(path, img);
    } catch (const cv::Exception& ex) {
      throw IoError(path, ": cannot write PNG: ", ex.what());
    }
    if (!ok) throw IoError(path, ": cannot write PNG");
    return;
  }
  if (e == ".npy") {
    std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::to_string(d.height) + ", " +
                         std::to_string(d.width) + "), }";
    // Pad so that magic(6) + version(2) + length(2) + header + '\n' is a multiple of 64.
    while ((10 + header.size() + 1) % 64 != 0) header.push_back(' ');
    header.push_back('\n');
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    if (!f) throw IoError(path, ": cannot open for writing");
    const char pre[8] = {'\x93', 'N', 'U', 'M', 'P', 'Y', 1, 0};
    f.write(pre, 8);
    const uint16_t hl = static_cast<uint16_t>(header.size());
    const char len[2] = {static_cast<char>(hl & 0xff), static_cast<char>(hl >> 8)};
    f.write(len, 2);
    f << header;
    f.write(reinterpret_cast<const char*>(d.depth_m.data()), static_cast<std::streamsize>(d.depth_m.size() * sizeof(float)));
    if (!f) throw IoError(path, ": write failed");
    return;
  }
  throw InvalidInput(path, ": depth images are written as .png or .npy, got '", e, "'");
}

}  // namespace tongs
