#include "robot/net.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstring>

namespace tongs::robot::net {
namespace {

using Clock = std::chrono::steady_clock;

int RemainingMs(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<Millis>(deadline - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(std::min<long long>(left, 1 << 30));
}

bool ResolveIpv4(const std::string& host, in_addr* out) {
  const std::string h = (host == "localhost" || host.empty()) ? "127.0.0.1" : host;
  return inet_pton(AF_INET, h.c_str(), out) == 1;
}

}  // namespace

Socket& Socket::operator=(Socket&& o) noexcept {
  if (this != &o) {
    Close();
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

void Socket::Shutdown() const {
  if (fd_ >= 0) ::shutdown(fd_, SHUT_RDWR);
}

void Socket::Close() {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
}

// A non-blocking TCP socket and the IPv4 address of host:port (`role` names the host in errors).
RobotResult<Socket> TcpSocket(const std::string& host, uint16_t port, const char* role, sockaddr_in& addr) {
  addr = sockaddr_in{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  if (!ResolveIpv4(host, &addr.sin_addr))
    return MakeRobotError(RobotErrorCode::kInvalidArgument, role, " '", host, "' is not a numeric IPv4 address");
  Socket s(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0));
  if (!s.valid()) return MakeRobotError(RobotErrorCode::kConnection, "socket(): ", std::strerror(errno));
  return s;
}

RobotResult<Socket> Connect(const std::string& host, uint16_t port, Millis timeout) {
  sockaddr_in addr;
  RobotResult<Socket> made = TcpSocket(host, port, "host", addr);
  if (!made) return made.error();
  Socket s = std::move(*made);
  int rc = ::connect(s.fd(), reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  if (rc != 0 && errno != EINPROGRESS)
    return MakeRobotError(RobotErrorCode::kConnection, "connect ", host, ":", port, ": ", std::strerror(errno));
  if (rc != 0) {
    pollfd p{s.fd(), POLLOUT, 0};
    rc = ::poll(&p, 1, static_cast<int>(timeout.count()));
    if (rc == 0) return MakeRobotError(RobotErrorCode::kTimeout, "connect ", host, ":", port, ": no answer in ", timeout.count(), " ms");
    int err = 0;
    socklen_t len = sizeof err;
    ::getsockopt(s.fd(), SOL_SOCKET, SO_ERROR, &err, &len);
    if (rc < 0 || err != 0)
      return MakeRobotError(RobotErrorCode::kConnection, "connect ", host, ":", port, ": ", std::strerror(err ? err : errno));
  }
  int one = 1;
  ::setsockopt(s.fd(), IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return s;
}

int WaitReadable(int fd, Millis timeout) {
  pollfd p{fd, POLLIN, 0};
  for (;;) {
    const int rc = ::poll(&p, 1, static_cast<int>(timeout.count()));
    if (rc < 0 && errno == EINTR) continue;
    return rc < 0 ? -1 : (rc == 0 ? 0 : 1);
  }
}

RobotStatus SendAll(int fd, const void* data, size_t n, Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t k = ::send(fd, p, n, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (k > 0) {
      p += k;
      n -= static_cast<size_t>(k);
      continue;
    }
    if (k < 0 && errno == EINTR) continue;
    if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      pollfd pf{fd, POLLOUT, 0};
      const int ms = RemainingMs(deadline);
      if (ms == 0 || ::poll(&pf, 1, ms) == 0)
        return MakeRobotError(RobotErrorCode::kTimeout, "send: peer not reading");
      continue;
    }
    return MakeRobotError(RobotErrorCode::kConnection, "send: ", std::strerror(errno));
  }
  return {};
}

RobotStatus RecvExact(int fd, void* data, size_t n, Millis timeout) {
  const auto deadline = Clock::now() + timeout;
  char* p = static_cast<char*>(data);
  while (n > 0) {
    const ssize_t k = ::recv(fd, p, n, MSG_DONTWAIT);
    if (k > 0) {
      p += k;
      n -= static_cast<size_t>(k);
      continue;
    }
    if (k == 0) return MakeRobotError(RobotErrorCode::kConnection, "connection closed by peer");
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK) {
      const int ms = RemainingMs(deadline);
      if (ms == 0 || WaitReadable(fd, Millis(ms)) == 0)
        return MakeRobotError(RobotErrorCode::kTimeout, "receive: no data in ", timeout.count(), " ms");
      continue;
    }
    return MakeRobotError(RobotErrorCode::kConnection, "receive: ", std::strerror(errno));
  }
  return {};
}

RobotResult<std::string> LineReader::ReadLine(int fd, Millis timeout, size_t max_len) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const size_t nl = buffer_.find('\n');
    if (nl != std::string::npos) {
      std::string line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      return line;
    }
    if (buffer_.size() > max_len)
      return MakeRobotError(RobotErrorCode::kProtocol, "line longer than ", max_len, " bytes");
    char chunk[512];
    const ssize_t k = ::recv(fd, chunk, sizeof chunk, MSG_DONTWAIT);
    if (k > 0) {
      buffer_.append(chunk, static_cast<size_t>(k));
      continue;
    }
    if (k == 0) return MakeRobotError(RobotErrorCode::kConnection, "connection closed by peer");
    if (errno == EINTR) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK)
      return MakeRobotError(RobotErrorCode::kConnection, "receive: ", std::strerror(errno));
    const int ms = RemainingMs(deadline);
    if (ms == 0 || WaitReadable(fd, Millis(ms)) == 0)
      return MakeRobotError(RobotErrorCode::kTimeout, "no reply line in ", timeout.count(), " ms");
  }
}

RobotStatus Listener::Listen(const std::string& host, uint16_t port, int backlog) {
  sockaddr_in addr;
  RobotResult<Socket> made = TcpSocket(host, port, "bind host", addr);
  if (!made) return made.error();
  Socket s = std::move(*made);
  int one = 1;
  ::setsockopt(s.fd(), SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(s.fd(), reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0)
    return MakeRobotError(RobotErrorCode::kConnection, "bind ", host, ":", port, ": ", std::strerror(errno));
  if (::listen(s.fd(), backlog) != 0)
    return MakeRobotError(RobotErrorCode::kConnection, "listen: ", std::strerror(errno));
  socklen_t len = sizeof addr;
  ::getsockname(s.fd(), reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  socket_ = std::move(s);
  return {};
}

RobotResult<Socket> Listener::Accept(Millis timeout) {
  if (!socket_.valid()) return MakeRobotError(RobotErrorCode::kConnection, "listener closed");
  const int r = WaitReadable(socket_.fd(), timeout);
  if (r == 0) return MakeRobotError(RobotErrorCode::kTimeout, "no connection in ", timeout.count(), " ms");
  const int fd = ::accept4(socket_.fd(), nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
  if (fd < 0) {
    if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
      return MakeRobotError(RobotErrorCode::kTimeout, "accept: spurious wakeup");
    return MakeRobotError(RobotErrorCode::kConnection, "accept: ", std::strerror(errno));
  }
  int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return Socket(fd);
}

void BeWriter::U16(uint16_t v) {
  U8(static_cast<uint8_t>(v >> 8));
  U8(static_cast<uint8_t>(v));
}
void BeWriter::U32(uint32_t v) {
  U16(static_cast<uint16_t>(v >> 16));
  U16(static_cast<uint16_t>(v));
}
void BeWriter::U64(uint64_t v) {
  U32(static_cast<uint32_t>(v >> 32));
  U32(static_cast<uint32_t>(v));
}
void BeWriter::F64(double v) { U64(std::bit_cast<uint64_t>(v)); }
void BeWriter::F32(float v) { U32(std::bit_cast<uint32_t>(v)); }
void BeWriter::PatchU16(size_t at, uint16_t v) {
  bytes_[at] = static_cast<char>(v >> 8);
  bytes_[at + 1] = static_cast<char>(v);
}
void BeWriter::PatchU32(size_t at, uint32_t v) {
  PatchU16(at, static_cast<uint16_t>(v >> 16));
  PatchU16(at + 2, static_cast<uint16_t>(v));
}

bool BeReader::Take(size_t n) {
  if (!ok_ || n_ - at_ < n) {
    ok_ = false;
    return false;
  }
  return true;
}
uint8_t BeReader::U8() { return Take(1) ? p_[at_++] : 0; }
uint16_t BeReader::U16() {
  if (!Take(2)) return 0;
  const uint16_t v = static_cast<uint16_t>((p_[at_] << 8) | p_[at_ + 1]);
  at_ += 2;
  return v;
}
uint32_t BeReader::U32() {
  const uint32_t hi = U16();
  return (hi << 16) | U16();
}
uint64_t BeReader::U64() {
  const uint64_t hi = U32();
  return (hi << 32) | U32();
}
double BeReader::F64() { return std::bit_cast<double>(U64()); }
float BeReader::F32() { return std::bit_cast<float>(U32()); }
std::string_view BeReader::Rest() {
  if (!ok_) return {};
  std::string_view s(reinterpret_cast<const char*>(p_ + at_), n_ - at_);
  at_ = n_;
  return s;
}
void BeReader::Skip(size_t n) {
  if (Take(n)) at_ += n;
}

}  // namespace tongs::robot::net
