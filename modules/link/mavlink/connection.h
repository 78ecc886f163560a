#pragma once
// Byte transports for the MAVLink link, named by MAVSDK-style connection
// URLs (issue 24):
//   udpin://HOST:PORT            listen on HOST:PORT; reply to whoever sent last
//   udpout://HOST:PORT           send to HOST:PORT first (from an ephemeral port)
//   serial:///dev/ttyS1[:BAUD]   the existing reconnecting serial port (default 57600)
// Boost.Asio stays out of this header.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "modules/common/status.h"

namespace touchdown::link::mavlink {

struct ConnectionUrl {
  enum class Kind { kUdpIn, kUdpOut, kSerial } kind = Kind::kUdpIn;
  std::string host;        // UDP: a numeric IPv4/IPv6 address or "localhost"
  uint16_t port = 0;
  std::string device;      // serial
  unsigned baud = 57600;
  std::string text;        // as given
};
// Parses and checks a URL; the error names what is wrong with it.
StatusOr<ConnectionUrl> ParseConnectionUrl(const std::string& url);

class Transport {
 public:
  struct Counters {
    uint64_t opens = 0, open_failures = 0, read_errors = 0, write_errors = 0;
    uint64_t bytes_in = 0, bytes_out = 0, datagrams_in = 0, datagrams_out = 0;
    uint64_t unsent_no_peer = 0;  // udpin: nothing heard yet, so nobody to send to
  };
  virtual ~Transport() = default;
  virtual Status Open() = 0;
  // Waits up to timeout_s; appends what arrived. Reopens a closed transport
  // at the reopen interval.
  virtual size_t Read(std::vector<uint8_t>* out, double timeout_s) = 0;
  virtual Status Write(const std::vector<uint8_t>& bytes) = 0;
  virtual bool is_open() const = 0;
  virtual Counters counters() const = 0;
  virtual std::string last_error() const = 0;
  // udpin: whether a peer has been heard (and so can be answered).
  virtual bool has_peer() const { return true; }
};

std::unique_ptr<Transport> MakeTransport(const ConnectionUrl& url, double reopen_interval_s = 0.5);

}  // namespace touchdown::link::mavlink
