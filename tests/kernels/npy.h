// Minimal .npy (format 1.0/2.0, little-endian, C order) reader for the candidate tests.
// Reads numeric arrays into std::vector<T> converting from the stored dtype (f4, f8, i4, u1).
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace tongs::test {

struct NpyArray {
  std::string dtype;           ///< e.g. "<f4"
  std::vector<std::size_t> shape;
  std::vector<char> bytes;
  std::size_t size() const {
    std::size_t n = 1;
    for (auto s : shape) n *= s;
    return n;
  }
  template <class T>
  std::vector<T> as() const {
    const std::size_t n = size();
    std::vector<T> out(n);
    auto get = [&](auto tag) {
      using S = decltype(tag);
      for (std::size_t i = 0; i < n; ++i) {
        S v;
        std::memcpy(&v, bytes.data() + i * sizeof(S), sizeof(S));
        out[i] = static_cast<T>(v);
      }
    };
    if (dtype == "<f4") get(float{});
    else if (dtype == "<f8") get(double{});
    else if (dtype == "<i4") get(int32_t{});
    else if (dtype == "<i8") get(int64_t{});
    else if (dtype == "|u1" || dtype == "<u1") get(uint8_t{});
    else throw std::runtime_error("npy: unsupported dtype " + dtype);
    return out;
  }
};

inline NpyArray ReadNpy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("npy: cannot open " + path);
  char magic[6];
  f.read(magic, 6);
  if (std::memcmp(magic, "\x93NUMPY", 6) != 0) throw std::runtime_error("npy: bad magic in " + path);
  uint8_t ver[2];
  f.read(reinterpret_cast<char*>(ver), 2);
  uint32_t hlen = 0;
  if (ver[0] == 1) {
    uint16_t h;
    f.read(reinterpret_cast<char*>(&h), 2);
    hlen = h;
  } else {
    f.read(reinterpret_cast<char*>(&hlen), 4);
  }
  std::string header(hlen, '\0');
  f.read(header.data(), hlen);
  NpyArray a;
  auto field = [&](const std::string& key) {
    const auto p = header.find("'" + key + "'");
    if (p == std::string::npos) throw std::runtime_error("npy: no " + key + " in " + path);
    return header.substr(header.find(':', p) + 1);
  };
  {
    std::string d = field("descr");
    const auto q0 = d.find('\''), q1 = d.find('\'', q0 + 1);
    a.dtype = d.substr(q0 + 1, q1 - q0 - 1);
  }
  if (field("fortran_order").find("True") < field("fortran_order").find(','))
    throw std::runtime_error("npy: fortran order unsupported: " + path);
  {
    std::string s = field("shape");
    s = s.substr(s.find('(') + 1, s.find(')') - s.find('(') - 1);
    std::stringstream ss(s);
    std::string tok;
    while (std::getline(ss, tok, ','))
      if (tok.find_first_of("0123456789") != std::string::npos) a.shape.push_back(std::stoul(tok));
  }
  const std::size_t item = static_cast<std::size_t>(std::stoi(a.dtype.substr(2)));
  a.bytes.resize(a.size() * item);
  f.read(a.bytes.data(), static_cast<std::streamsize>(a.bytes.size()));
  if (!f) throw std::runtime_error("npy: truncated " + path);
  return a;
}

}  // namespace tongs::test
