// A minimal reader for NumPy .npy files (format 1.0/2.0, C order, little-endian), for tests.
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

namespace tongs::test {

struct NpyArray {
  std::string descr;               // e.g. "<f4", "|u1", "<i4"
  std::vector<std::size_t> shape;
  std::vector<uint8_t> bytes;      // raw data, C order

  std::size_t count() const {
    std::size_t n = 1;
    for (std::size_t s : shape) n *= s;
    return n;
  }
  template <class T>
  std::vector<T> As() const {
    std::vector<T> v(bytes.size() / sizeof(T));
    std::memcpy(v.data(), bytes.data(), v.size() * sizeof(T));
    return v;
  }
};

inline NpyArray ReadNpy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot open " + path);
  std::vector<uint8_t> b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0)
    throw std::runtime_error(path + ": not a .npy file");
  const int major = b[6];
  std::size_t header_len, pos;
  if (major == 1) {
    header_len = b[8] | (b[9] << 8);
    pos = 10;
  } else {
    if (b.size() < 12) throw std::runtime_error(path + ": truncated");
    header_len = b[8] | (b[9] << 8) | (b[10] << 16) | (static_cast<std::size_t>(b[11]) << 24);
    pos = 12;
  }
  if (b.size() < pos + header_len) throw std::runtime_error(path + ": truncated header");
  const std::string h(reinterpret_cast<const char*>(b.data() + pos), header_len);
  NpyArray a;
  auto value_of = [&](const std::string& key) {
    const std::size_t k = h.find("'" + key + "'");
    if (k == std::string::npos) throw std::runtime_error(path + ": no " + key);
    return h.find(':', k) + 1;
  };
  std::size_t d = h.find('\'', value_of("descr"));
  a.descr = h.substr(d + 1, h.find('\'', d + 1) - d - 1);
  if (h.find("True", value_of("fortran_order")) == h.find_first_not_of(' ', value_of("fortran_order")))
    throw std::runtime_error(path + ": fortran order not supported");
  std::size_t s = h.find('(', value_of("shape")) + 1;
  const std::size_t e = h.find(')', s);
  while (s < e) {
    const std::size_t c = std::min(h.find(',', s), e);
    const std::string tok = h.substr(s, c - s);
    if (tok.find_first_not_of(' ') != std::string::npos) a.shape.push_back(std::stoul(tok));
    s = c + 1;
  }
  std::size_t item = 1;
  if (a.descr.size() >= 3) item = std::stoul(a.descr.substr(2));
  if (a.descr[0] == '>') throw std::runtime_error(path + ": big-endian not supported");
  pos += header_len;
  const std::size_t need = a.count() * item;
  if (b.size() - pos != need) throw std::runtime_error(path + ": data size mismatch");
  a.bytes.assign(b.begin() + static_cast<std::ptrdiff_t>(pos), b.end());
  return a;
}

}  // namespace tongs::test
