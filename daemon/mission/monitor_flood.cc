#include "daemon/mission/monitor_flood.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

namespace touchdown {
namespace {

using Clock = std::chrono::steady_clock;

int Connect(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool SendAll(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

// One GET /api/status: the answer's latency [ms], or < 0 on no 200 within `timeout`.
double Probe(int port, std::chrono::milliseconds timeout) {
  const auto t0 = Clock::now();
  const int fd = Connect(port);
  if (fd < 0) return -1;
  std::string reply;
  bool ok = SendAll(fd, "GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
  while (ok) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(t0 + timeout - Clock::now()).count();
    pollfd p{fd, POLLIN, 0};
    if (left <= 0 || ::poll(&p, 1, static_cast<int>(left)) <= 0) {
      ok = false;
      break;
    }
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;  // closed: the whole answer is in
    reply.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
  if (!ok || reply.rfind("HTTP/1.1 200", 0) != 0) return -1;
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

}  // namespace

std::future<FloodResult> StartMonitorFlood(int port, int connections, double wall_s) {
  return std::async(std::launch::async, [port, connections, wall_s] {
    FloodResult r;
    std::vector<int> idle;
    for (int i = 0; i < connections; ++i) {
      const int fd = Connect(port);
      if (fd < 0) continue;
      (void)SendAll(fd, "GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n");  // half a request, then nothing
      idle.push_back(fd);
    }
    r.connections = static_cast<int>(idle.size());
    std::vector<double> ms;
    const auto until = Clock::now() + std::chrono::duration<double>(wall_s);
    do {
      const double t = Probe(port, std::chrono::milliseconds(2000));
      ++r.probes;
      if (t < 0) {
        ++r.failures;
      } else {
        ms.push_back(t);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    } while (Clock::now() < until);
    for (int fd : idle) ::close(fd);
    if (!ms.empty()) {
      std::sort(ms.begin(), ms.end());
      r.worst_ms = ms.back();
      r.median_ms = ms[ms.size() / 2];
    }
    if (r.failures) r.worst_ms = std::max(r.worst_ms, 2000.0);
    return r;
  });
}

}  // namespace touchdown
