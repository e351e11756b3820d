#include "skystitch/net/mavlink_udp.h"

#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <regex>
#include <vector>

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>

#include "skystitch/util/timer.h"

namespace skystitch {

Result<std::unique_ptr<MavlinkUdpListener>> MavlinkUdpListener::open(const std::string& url) {
  static const std::regex form(R"(udp://([^:/]*):([0-9]{1,5}))");
  std::smatch m;
  if (!std::regex_match(url, m, form))
    return Status::error("--mavlink " + url +
                         ": expected udp://HOST:PORT (HOST 0.0.0.0 for every interface)");
  const std::string host = m[1].str().empty() ? "0.0.0.0" : m[1].str();
  const int port = std::stoi(m[2].str());
  if (port > 65535) return Status::error("--mavlink " + url + ": port " + m[2].str() + " is not a UDP port");
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* found = nullptr;
  if (const int r = getaddrinfo(host.c_str(), nullptr, &hints, &found); r != 0 || found == nullptr)
    return Status::error("--mavlink " + url + ": cannot resolve " + host + ": " + gai_strerror(r));
  sockaddr_in addr = *reinterpret_cast<const sockaddr_in*>(found->ai_addr);
  freeaddrinfo(found);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  const bool multicast = IN_MULTICAST(ntohl(addr.sin_addr.s_addr));
  std::unique_ptr<MavlinkUdpListener> l(new MavlinkUdpListener());
  l->fd_ = socket(AF_INET, SOCK_DGRAM, 0);
  if (l->fd_ < 0) return Status::error("--mavlink " + url + ": socket: " + std::strerror(errno));
  sockaddr_in bind_addr = addr;
  if (multicast) {  // several listeners may share a group; a unicast port in use is an error
    const int yes = 1;
    setsockopt(l->fd_, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    bind_addr.sin_addr.s_addr = htonl(INADDR_ANY);
  }
  if (bind(l->fd_, reinterpret_cast<const sockaddr*>(&bind_addr), sizeof bind_addr) != 0)
    return Status::error("--mavlink " + url + ": cannot listen: " + std::strerror(errno));
  if (multicast) {
    ip_mreq group{};
    group.imr_multiaddr = addr.sin_addr;
    group.imr_interface.s_addr = htonl(INADDR_ANY);
    if (setsockopt(l->fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &group, sizeof group) != 0)
      return Status::error("--mavlink " + url + ": cannot join the multicast group: " + std::strerror(errno));
  }
  sockaddr_in bound{};
  socklen_t len = sizeof bound;
  getsockname(l->fd_, reinterpret_cast<sockaddr*>(&bound), &len);
  l->port_ = ntohs(bound.sin_port);
  l->thread_ = std::thread([p = l.get()] { p->run(); });
  return l;
}

MavlinkUdpListener::~MavlinkUdpListener() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (fd_ >= 0) close(fd_);
}

void MavlinkUdpListener::run() {
  std::vector<uint8_t> buffer(65536);
  while (!stop_.load()) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;  // the stop flag is looked at every 100 ms
    const ssize_t n = recv(fd_, buffer.data(), buffer.size(), 0);
    if (n <= 0) continue;
    const int64_t now = wall_clock_us();
    ++datagrams_;
    std::lock_guard<std::mutex> lock(mutex_);
    telemetry_.feed(std::span<const uint8_t>(buffer.data(), static_cast<size_t>(n)), now);
  }
}

std::optional<TelemetrySample> MavlinkUdpListener::at(int64_t t_us) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return telemetry_.at(t_us);
}

mavlink::Stats MavlinkUdpListener::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return telemetry_.stats();
}

}  // namespace skystitch
