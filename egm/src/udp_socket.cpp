#include "optrack/egm/udp_socket.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>  // ppoll (_GNU_SOURCE, g++ defines it)
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <stdexcept>

namespace optrack::egm {

namespace {

sockaddr_in resolve(const Endpoint& e) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(e.port));
  if (e.host.empty() || e.host == "0.0.0.0") {
    a.sin_addr.s_addr = htonl(INADDR_ANY);
    return a;
  }
  if (inet_pton(AF_INET, e.host.c_str(), &a.sin_addr) == 1) return a;
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  if (getaddrinfo(e.host.c_str(), nullptr, &hints, &res) != 0 || res == nullptr) {
    // Bad input rather than a failure of the machine: the caller names it as such.
    throw std::invalid_argument("cannot resolve host '" + e.host + "' (EGM runs over IPv4: an IPv4 address or a name)");
  }
  a.sin_addr = reinterpret_cast<sockaddr_in*>(res->ai_addr)->sin_addr;
  freeaddrinfo(res);
  return a;
}

}  // namespace

std::optional<Endpoint> parse_endpoint(std::string_view text, std::string* why) {
  const auto colon = text.rfind(':');
  if (colon == std::string_view::npos || colon == 0) {
    if (why) *why = "expected HOST:PORT, e.g. 127.0.0.1:6510";
    return std::nullopt;
  }
  Endpoint e;
  e.host = std::string(text.substr(0, colon));
  const std::string_view p = text.substr(colon + 1);
  int port = -1;
  const auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), port);
  if (ec != std::errc() || end != p.data() + p.size() || port < 0 || port > 65535) {
    if (why) *why = "the port must be a number in [0, 65535]";
    return std::nullopt;
  }
  e.port = port;
  return e;
}

UdpSocket::UdpSocket(const Endpoint& local) {
  if (local.port < 0 || local.port > 65535) throw std::runtime_error("port " + std::to_string(local.port) + " out of range");
  const sockaddr_in a = resolve(local);
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
  if (::bind(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd_);
    throw std::runtime_error("cannot bind UDP " + local.to_string() + ": " + why);
  }
  sockaddr_in bound{};
  socklen_t len = sizeof bound;
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&bound), &len);
  port_ = ntohs(bound.sin_port);
}

UdpSocket::~UdpSocket() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpSocket::Source::operator==(const Source& o) const {
  return std::memcmp(bytes, o.bytes, sizeof bytes) == 0;
}

void UdpSocket::set_peer(const Endpoint& peer) {
  const sockaddr_in a = resolve(peer);
  static_assert(sizeof a <= sizeof peer_.bytes);
  std::memcpy(peer_.bytes, &a, sizeof a);
  has_peer_ = true;
}

void UdpSocket::set_peer(const Source& source) {
  peer_ = source;
  has_peer_ = true;
}

bool UdpSocket::send(std::string_view bytes) {
  if (!has_peer_) return false;
  const ssize_t n = ::sendto(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT, reinterpret_cast<const sockaddr*>(peer_.bytes),
                             sizeof(sockaddr_in));
  return n == static_cast<ssize_t>(bytes.size());
}

std::optional<std::string> UdpSocket::receive(Clock::time_point deadline, Source* from_out) {
  char buf[65536];
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now()).count();
    pollfd p{fd_, POLLIN, 0};
    // ppoll waits to the microsecond (poll's milliseconds are a quarter of an EGM cycle).
    timespec ts{};
    if (left > 0) {
      ts.tv_sec = static_cast<time_t>(left / 1000000000);
      ts.tv_nsec = static_cast<long>(left % 1000000000);
    }
    const int r = ::ppoll(&p, 1, &ts, nullptr);
    if (r < 0 && errno != EINTR) return std::nullopt;
    if (r > 0 && (p.revents & POLLIN)) {
      sockaddr_in from{};
      socklen_t len = sizeof from;
      const ssize_t n = ::recvfrom(fd_, buf, sizeof buf, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &len);
      if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR || errno == ECONNREFUSED) continue;
        return std::nullopt;
      }
      if (from_out != nullptr) {
        *from_out = Source{};
        std::memcpy(from_out->bytes, &from, sizeof from);
      }
      return std::string(buf, static_cast<std::size_t>(n));
    }
    if (left <= 0) return std::nullopt;
  }
}

}  // namespace optrack::egm
