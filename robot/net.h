// Minimal POSIX TCP helpers for the robot backends and the loopback simulators: connect, listen,
// accept, send and receive, every one bounded by a timeout (poll), never SIGPIPE. IPv4 only; the
// simulators bind 127.0.0.1 by default. Internal to robot/ (tests use it too).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "robot/robot_error.h"

namespace tongs::robot::net {

/// Owns a socket descriptor. Shutdown() may be called from another thread to wake a blocked
/// reader; Close() only by the owner once no other thread uses the descriptor.
class Socket {
 public:
  Socket() = default;
  explicit Socket(int fd) : fd_(fd) {}
  ~Socket() { Close(); }
  Socket(Socket&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  Socket& operator=(Socket&& o) noexcept;
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;

  int fd() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  void Shutdown() const;
  void Close();

 private:
  int fd_ = -1;
};

/// Connects to host:port (numeric IPv4 or "localhost") within `timeout`.
RobotResult<Socket> Connect(const std::string& host, uint16_t port, Millis timeout);

/// Sends all bytes; kTimeout if the peer does not drain them in time, kConnection if it is gone.
RobotStatus SendAll(int fd, const void* data, size_t n, Millis timeout);
inline RobotStatus SendAll(int fd, std::string_view s, Millis timeout) {
  return SendAll(fd, s.data(), s.size(), timeout);
}
/// Receives exactly n bytes; kTimeout, or kConnection when the peer closes (a truncated packet).
RobotStatus RecvExact(int fd, void* data, size_t n, Millis timeout);
/// Waits until fd is readable: 1 readable (or closed/error), 0 timeout, -1 poll error.
int WaitReadable(int fd, Millis timeout);

/// Newline-framed reader (Dashboard): buffers bytes across reads, one line per call.
class LineReader {
 public:
  /// Next line without the trailing "\n" (and right-trimmed). kProtocol if longer than max_len.
  RobotResult<std::string> ReadLine(int fd, Millis timeout, size_t max_len = 4096);
  void Clear() { buffer_.clear(); }

 private:
  std::string buffer_;
};

/// Listening socket on host:port (port 0 = ephemeral; port() tells which one was bound).
class Listener {
 public:
  RobotStatus Listen(const std::string& host, uint16_t port, int backlog = 4);
  uint16_t port() const { return port_; }
  bool valid() const { return socket_.valid(); }
  /// Accepts one connection, waiting at most `timeout`; kTimeout when none came.
  RobotResult<Socket> Accept(Millis timeout);
  void Close() { socket_.Close(); }
  int fd() const { return socket_.fd(); }

 private:
  Socket socket_;
  uint16_t port_ = 0;
};

/// Big-endian (network order) field writer / reader for the UR binary protocols.
class BeWriter {
 public:
  void U8(uint8_t v) { bytes_.push_back(static_cast<char>(v)); }
  void U16(uint16_t v);
  void U32(uint32_t v);
  void I32(int32_t v) { U32(static_cast<uint32_t>(v)); }
  void U64(uint64_t v);
  void F64(double v);
  void F32(float v);
  void Str(std::string_view s) { bytes_.append(s); }
  std::string& bytes() { return bytes_; }
  size_t size() const { return bytes_.size(); }
  /// Overwrites a 16-bit / 32-bit big-endian field at offset (length prefixes).
  void PatchU16(size_t at, uint16_t v);
  void PatchU32(size_t at, uint32_t v);

 private:
  std::string bytes_;
};

class BeReader {
 public:
  BeReader(const void* data, size_t n) : p_(static_cast<const uint8_t*>(data)), n_(n) {}
  explicit BeReader(std::string_view s) : BeReader(s.data(), s.size()) {}
  uint8_t U8();
  uint16_t U16();
  uint32_t U32();
  int32_t I32() { return static_cast<int32_t>(U32()); }
  uint64_t U64();
  double F64();
  float F32();
  std::string_view Rest();
  void Skip(size_t n);
  size_t remaining() const { return ok_ ? n_ - at_ : 0; }
  size_t offset() const { return at_; }
  /// False once any read ran past the end (values read after that are 0).
  bool ok() const { return ok_; }

 private:
  bool Take(size_t n);
  const uint8_t* p_;
  size_t n_;
  size_t at_ = 0;
  bool ok_ = true;
};

}  // namespace tongs::robot::net
