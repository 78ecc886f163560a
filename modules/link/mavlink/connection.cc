#include "modules/link/mavlink/connection.h"

#include <array>
#include <chrono>
#include <cstdlib>
#include <optional>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>

#include "modules/link/serial_port.h"

namespace touchdown::link::mavlink {
namespace {

namespace asio = boost::asio;
using udp = asio::ip::udp;

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(std::max(0.0, s)));
}

Status UrlError(const std::string& url, const std::string& why) {
  return Status::Error("link.mavlink.url '" + url + "': " + why +
                       " (expected udpin://HOST:PORT, udpout://HOST:PORT or serial:///dev/DEVICE[:BAUD])");
}

bool ParseUnsigned(const std::string& s, unsigned long max, unsigned long* v) {
  if (s.empty() || s.size() > 10 || s.find_first_not_of("0123456789") != std::string::npos) return false;
  *v = std::strtoul(s.c_str(), nullptr, 10);
  return *v <= max;
}

class SerialTransport final : public Transport {
 public:
  SerialTransport(const ConnectionUrl& url, double reopen_s) : port_(Options(url, reopen_s)) {}
  Status Open() override { return port_.Open(); }
  size_t Read(std::vector<uint8_t>* out, double timeout_s) override { return port_.Read(out, timeout_s); }
  Status Write(const std::vector<uint8_t>& bytes) override { return port_.Write(bytes); }
  bool is_open() const override { return port_.is_open(); }
  Counters counters() const override {
    const auto& c = port_.counters();
    Counters t;
    t.opens = c.opens;
    t.open_failures = c.open_failures;
    t.read_errors = c.read_errors;
    t.write_errors = c.write_errors + c.write_timeouts;
    t.bytes_in = c.bytes_in;
    t.bytes_out = c.bytes_out;
    return t;
  }
  std::string last_error() const override { return port_.last_error(); }

 private:
  static SerialOptions Options(const ConnectionUrl& url, double reopen_s) {
    SerialOptions o;
    o.device = url.device;
    o.baud = url.baud;
    o.reopen_interval_s = reopen_s;
    return o;
  }
  SerialPort port_;
};

class UdpTransport final : public Transport {
 public:
  UdpTransport(const ConnectionUrl& url, double reopen_s) : url_(url), reopen_s_(reopen_s) {}
  ~UdpTransport() override { Close(); }

  Status Open() override {
    Close();
    next_open_ = std::chrono::steady_clock::now() + Seconds(reopen_s_);
    boost::system::error_code ec;
    const auto address = asio::ip::make_address(url_.host == "localhost" ? "127.0.0.1" : url_.host, ec);
    if (ec) return Fail("bad address " + url_.host + ": " + ec.message());
    const udp::endpoint ep(address, url_.port);
    socket_.open(ep.protocol(), ec);
    if (!ec && url_.kind == ConnectionUrl::Kind::kUdpIn) {
      socket_.set_option(udp::socket::reuse_address(true), ec);
      if (!ec) socket_.bind(ep, ec);
    } else if (!ec) {
      peer_ = ep;  // udpout: the destination is known up front
    }
    if (ec) return Fail("cannot open " + url_.text + ": " + ec.message());
    ++counters_.opens;
    return Status::Ok();
  }

  size_t Read(std::vector<uint8_t>* out, double timeout_s) override {
    if (!EnsureOpen()) {
      std::this_thread::sleep_for(Seconds(std::min(timeout_s, reopen_s_)));
      return 0;
    }
    size_t total = 0;
    const auto deadline = std::chrono::steady_clock::now() + Seconds(timeout_s);
    for (;;) {  // every datagram already queued, or the first one within the timeout
      bool done = false;
      size_t n = 0;
      boost::system::error_code result;
      udp::endpoint from;
      socket_.async_receive_from(asio::buffer(buf_), from, [&](const boost::system::error_code& ec, size_t k) {
        result = ec;
        n = k;
        done = true;
      });
      io_.restart();
      if (total == 0) io_.run_until(deadline); else io_.poll();
      if (!done) {
        boost::system::error_code ignored;
        socket_.cancel(ignored);
        io_.restart();
        io_.run();
      }
      if (result && result != asio::error::operation_aborted) {
        // ICMP port unreachable (udpout to a peer not listening yet) and the like: not fatal for UDP.
        ++counters_.read_errors;
        last_error_ = url_.text + ": receive failed: " + result.message();
        if (result != asio::error::connection_refused) Close();
        return total;
      }
      if (!done || result || n == 0) return total;
      if (url_.kind == ConnectionUrl::Kind::kUdpIn) peer_ = from;  // reply to the sender
      out->insert(out->end(), buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(n));
      total += n;
      counters_.bytes_in += n;
      ++counters_.datagrams_in;
    }
  }

  Status Write(const std::vector<uint8_t>& bytes) override {
    if (!EnsureOpen()) {
      ++counters_.write_errors;
      return Status::Error(last_error_.empty() ? url_.text + ": not open" : last_error_);
    }
    if (!peer_) {
      ++counters_.unsent_no_peer;
      return Status::Error(url_.text + ": no peer heard yet to reply to");
    }
    boost::system::error_code ec;
    const size_t n = socket_.send_to(asio::buffer(bytes), *peer_, 0, ec);
    if (ec || n != bytes.size()) {
      ++counters_.write_errors;
      last_error_ = url_.text + ": send failed: " + (ec ? ec.message() : "short datagram");
      return Status::Error(last_error_);
    }
    counters_.bytes_out += n;
    ++counters_.datagrams_out;
    return Status::Ok();
  }

  bool is_open() const override { return socket_.is_open(); }
  Counters counters() const override { return counters_; }
  std::string last_error() const override { return last_error_; }
  bool has_peer() const override { return peer_.has_value(); }

 private:
  void Close() {
    boost::system::error_code ec;
    if (socket_.is_open()) socket_.close(ec);
  }
  bool EnsureOpen() {
    if (socket_.is_open()) return true;
    if (std::chrono::steady_clock::now() < next_open_) return false;
    return Open().ok();
  }
  Status Fail(const std::string& why) {
    Close();
    ++counters_.open_failures;
    last_error_ = url_.text + ": " + why;
    return Status::Error(last_error_);
  }

  ConnectionUrl url_;
  double reopen_s_;
  asio::io_context io_;
  udp::socket socket_{io_};
  std::optional<udp::endpoint> peer_;
  std::array<uint8_t, 65536> buf_{};
  std::chrono::steady_clock::time_point next_open_{};
  Counters counters_;
  std::string last_error_;
};

}  // namespace

StatusOr<ConnectionUrl> ParseConnectionUrl(const std::string& url) {
  ConnectionUrl u;
  u.text = url;
  const size_t sep = url.find("://");
  if (sep == std::string::npos) return UrlError(url, "no scheme");
  const std::string scheme = url.substr(0, sep), rest = url.substr(sep + 3);
  if (scheme == "serial") {
    // serial:///dev/ttyS1[:BAUD]: the path is absolute; a last ':' with digits after is the baud.
    if (rest.empty() || rest[0] != '/') return UrlError(url, "the serial device must be an absolute path");
    const size_t colon = rest.rfind(':');
    u.device = rest;
    if (colon != std::string::npos) {
      unsigned long baud = 0;
      if (!ParseUnsigned(rest.substr(colon + 1), 4000000, &baud)) return UrlError(url, "bad baud rate '" + rest.substr(colon + 1) + "'");
      u.device = rest.substr(0, colon);
      u.baud = static_cast<unsigned>(baud);
    }
    SerialOptions o;
    o.device = u.device;
    o.baud = u.baud;
    if (Status s = o.Validate(); !s.ok()) return UrlError(url, s.message());
    u.kind = ConnectionUrl::Kind::kSerial;
    return u;
  }
  if (scheme != "udpin" && scheme != "udpout") return UrlError(url, "unknown scheme '" + scheme + "'");
  u.kind = scheme == "udpin" ? ConnectionUrl::Kind::kUdpIn : ConnectionUrl::Kind::kUdpOut;
  const size_t colon = rest.rfind(':');
  if (colon == std::string::npos || colon == 0) return UrlError(url, "HOST:PORT expected");
  u.host = rest.substr(0, colon);
  if (u.host.size() > 2 && u.host.front() == '[' && u.host.back() == ']') u.host = u.host.substr(1, u.host.size() - 2);
  unsigned long port = 0;
  if (!ParseUnsigned(rest.substr(colon + 1), 65535, &port) || port == 0) return UrlError(url, "bad port '" + rest.substr(colon + 1) + "'");
  u.port = static_cast<uint16_t>(port);
  boost::system::error_code ec;
  if (u.host != "localhost") (void)asio::ip::make_address(u.host, ec);
  if (ec) return UrlError(url, "'" + u.host + "' is not a numeric address");
  if (u.kind == ConnectionUrl::Kind::kUdpOut && (u.host == "0.0.0.0" || u.host == "::")) {
    return UrlError(url, "udpout needs a destination address, not " + u.host);
  }
  return u;
}

std::unique_ptr<Transport> MakeTransport(const ConnectionUrl& url, double reopen_interval_s) {
  if (url.kind == ConnectionUrl::Kind::kSerial) return std::make_unique<SerialTransport>(url, reopen_interval_s);
  return std::make_unique<UdpTransport>(url, reopen_interval_s);
}

}  // namespace touchdown::link::mavlink
