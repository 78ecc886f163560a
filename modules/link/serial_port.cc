#include "modules/link/serial_port.h"

#include <array>
#include <chrono>
#include <cmath>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/serial_port.hpp>
#include <boost/asio/write.hpp>

namespace touchdown::link {
namespace {

namespace asio = boost::asio;

bool StandardBaud(unsigned b) {
  for (unsigned s : {1200u, 2400u, 4800u, 9600u, 19200u, 38400u, 57600u, 115200u, 230400u, 460800u, 921600u}) {
    if (b == s) return true;
  }
  return false;
}

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(std::max(0.0, s)));
}

}  // namespace

Status SerialOptions::Validate() const {
  if (device.empty()) return Status::Error("link.device must name a serial device");
  if (!StandardBaud(baud)) {
    return Status::Error("link.baud " + std::to_string(baud) + " is not a standard rate (1200 .. 921600)");
  }
  if (!(reopen_interval_s > 0 && reopen_interval_s <= 60)) return Status::Error("link.reopen_interval_s must be in (0, 60]" + Got(reopen_interval_s));
  if (!(write_timeout_s > 0 && write_timeout_s <= 10)) return Status::Error("link.write_timeout_s must be in (0, 10]" + Got(write_timeout_s));
  return Status::Ok();
}

struct SerialPort::Impl {
  asio::io_context io;
  asio::serial_port port{io};
  std::chrono::steady_clock::time_point next_open_attempt{};
  std::array<uint8_t, 4096> buf{};
};

SerialPort::SerialPort(SerialOptions options) : options_(std::move(options)), impl_(std::make_unique<Impl>()) {}
SerialPort::~SerialPort() { Close(); }

bool SerialPort::is_open() const { return impl_->port.is_open(); }

void SerialPort::Close() {
  boost::system::error_code ec;
  if (impl_->port.is_open()) impl_->port.close(ec);
}

Status SerialPort::Open() {
  Close();
  impl_->next_open_attempt = std::chrono::steady_clock::now() + Seconds(options_.reopen_interval_s);
  boost::system::error_code ec;
  impl_->port.open(options_.device, ec);
  auto set = [&](const auto& option) {
    if (!ec) impl_->port.set_option(option, ec);
  };
  set(asio::serial_port_base::baud_rate(options_.baud));
  set(asio::serial_port_base::character_size(8));
  set(asio::serial_port_base::parity(asio::serial_port_base::parity::none));
  set(asio::serial_port_base::stop_bits(asio::serial_port_base::stop_bits::one));
  set(asio::serial_port_base::flow_control(asio::serial_port_base::flow_control::none));
  if (ec) {
    Close();
    ++counters_.open_failures;
    last_error_ = options_.device + ": cannot open serial port: " + ec.message();
    return Status::Error(last_error_);
  }
  ++counters_.opens;
  return Status::Ok();
}

bool SerialPort::EnsureOpen() {
  if (is_open()) return true;
  if (std::chrono::steady_clock::now() < impl_->next_open_attempt) return false;
  return Open().ok();
}

size_t SerialPort::Read(std::vector<uint8_t>* out, double timeout_s) {
  if (!EnsureOpen()) {
    // Device gone: wait out the timeout (or until the next open attempt, if sooner) and report nothing.
    const auto until = std::min(std::chrono::steady_clock::now() + Seconds(timeout_s), impl_->next_open_attempt);
    std::this_thread::sleep_until(until);
    return 0;
  }
  bool done = false;
  size_t n = 0;
  boost::system::error_code result;
  impl_->port.async_read_some(asio::buffer(impl_->buf), [&](const boost::system::error_code& ec, size_t k) {
    result = ec;
    n = k;
    done = true;
  });
  impl_->io.restart();
  impl_->io.run_for(Seconds(timeout_s));
  if (!done) {
    boost::system::error_code ignored;
    impl_->port.cancel(ignored);
    impl_->io.restart();
    impl_->io.run();  // completes the handler (operation_aborted, or the bytes that just arrived)
  }
  if (n > 0) {
    out->insert(out->end(), impl_->buf.begin(), impl_->buf.begin() + static_cast<std::ptrdiff_t>(n));
    counters_.bytes_in += n;
  }
  if (result && result != asio::error::operation_aborted) {
    // EOF or EIO: the device hung up or vanished. Close; a later call reopens.
    ++counters_.read_errors;
    last_error_ = options_.device + ": read failed: " + result.message();
    Close();
  }
  return n;
}

Status SerialPort::Write(const std::vector<uint8_t>& bytes) {
  if (!EnsureOpen()) {
    ++counters_.write_errors;
    return Status::Error(last_error_.empty() ? options_.device + ": not open" : last_error_);
  }
  bool done = false;
  size_t n = 0;
  boost::system::error_code result;
  asio::async_write(impl_->port, asio::buffer(bytes), [&](const boost::system::error_code& ec, size_t k) {
    result = ec;
    n = k;
    done = true;
  });
  impl_->io.restart();
  impl_->io.run_for(Seconds(options_.write_timeout_s));
  if (!done) {
    boost::system::error_code ignored;
    impl_->port.cancel(ignored);
    impl_->io.restart();
    impl_->io.run();
  }
  counters_.bytes_out += n;
  if (n == bytes.size() && !result) return Status::Ok();
  if (result == asio::error::operation_aborted) {
    ++counters_.write_timeouts;
    last_error_ = options_.device + ": write timed out after " + std::to_string(n) + " of " + std::to_string(bytes.size()) + " bytes";
  } else {
    ++counters_.write_errors;
    last_error_ = options_.device + ": write failed: " + result.message();
    Close();
  }
  return Status::Error(last_error_);
}

std::vector<Message> SerialLink::Poll(double timeout_s) {
  scratch_.clear();
  port_.Read(&scratch_, timeout_s);
  if (port_.counters().opens != opens_seen_) {  // reconnected: bytes from before are meaningless
    opens_seen_ = port_.counters().opens;
    decoder_.Reset();
  }
  decoder_.Feed(scratch_.data(), scratch_.size());
  std::vector<Message> out;
  while (auto m = decoder_.Next()) out.push_back(std::move(*m));
  return out;
}

}  // namespace touchdown::link
