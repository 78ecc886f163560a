#pragma once
// RS-232 port for the vehicle link (DESIGN §10): 8N1, no flow control, baud
// from config (default 115200), through Boost.Asio — which stays out of this
// header. The port survives the device going away: a read or write error
// (unplugged USB adapter, hung-up pty) closes it, and later calls reopen it,
// no more often than `reopen_interval_s`. One thread uses a port.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "modules/common/status.h"
#include "modules/link/protocol.h"
#include "modules/link/vehicle_link.h"

namespace touchdown::link {

struct SerialOptions {
  std::string device;            // e.g. /dev/ttyS0, /dev/ttyUSB0, a pty path
  unsigned baud = 115200;        // one of the standard POSIX rates 1200 .. 921600
  double reopen_interval_s = 0.5;
  double write_timeout_s = 0.5;  // a frame not written by then is dropped (counted)
  Status Validate() const;
};

class SerialPort {
 public:
  struct Counters {
    uint64_t opens = 0, open_failures = 0, read_errors = 0, write_errors = 0, write_timeouts = 0;
    uint64_t bytes_in = 0, bytes_out = 0;
  };

  explicit SerialPort(SerialOptions options);
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Opens now (closing first if open). The error names the device.
  Status Open();
  void Close();
  bool is_open() const;

  // Waits up to `timeout_s` for bytes and appends what arrived to `out`
  // (returns the count). While the device is gone it retries the open at
  // the reopen interval and otherwise just waits out the timeout.
  size_t Read(std::vector<uint8_t>* out, double timeout_s);
  // Writes all bytes within the write timeout; an error names the device.
  Status Write(const std::vector<uint8_t>& bytes);

  const Counters& counters() const { return counters_; }
  const SerialOptions& options() const { return options_; }
  // The last open/read/write error (empty if none yet).
  const std::string& last_error() const { return last_error_; }

 private:
  bool EnsureOpen();
  struct Impl;
  SerialOptions options_;
  std::unique_ptr<Impl> impl_;
  Counters counters_;
  std::string last_error_;
};

// A serial port with the protocol on top: decoded messages in, encoded frames
// out. A reopen drops any partial frame buffered from before.
class SerialLink final : public VehicleLink {
 public:
  explicit SerialLink(SerialOptions options) : port_(std::move(options)) {}
  Status Open() override { return port_.Open(); }
  // Reads for up to `timeout_s` and returns every valid message that arrived.
  std::vector<Message> Poll(double timeout_s) override;
  Status Send(const Message& m) override { return port_.Write(Encode(m)); }
  Decoder::Counters decoder_counters() const override { return decoder_.counters(); }
  bool is_open() const override { return port_.is_open(); }
  uint64_t opens() const override { return port_.counters().opens; }

  SerialPort& port() { return port_; }
  const SerialPort& port() const { return port_; }

 private:
  SerialPort port_;
  Decoder decoder_;
  uint64_t opens_seen_ = 0;
  std::vector<uint8_t> scratch_;
};

}  // namespace touchdown::link
