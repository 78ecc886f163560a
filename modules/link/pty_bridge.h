#pragma once
// Two pseudo-terminals joined back to back — a null-modem cable in software —
// each reachable through a stable path (a symlink to its /dev/pts node), so
// two programs that each open "a serial device" talk to each other. Used by
// the closed-loop simulation and the link tests. Stop() makes both devices
// vanish (paths removed, every open descriptor sees a hang-up); Start()
// brings them back at the same paths, as a re-plugged USB adapter would.
// Bytes a side cannot take (its reader stalled) are dropped and counted, as
// on a real line. POSIX only.

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "modules/common/status.h"

namespace touchdown::link {

class PtyBridge {
 public:
  PtyBridge(std::string path_a, std::string path_b);
  ~PtyBridge();
  PtyBridge(const PtyBridge&) = delete;
  PtyBridge& operator=(const PtyBridge&) = delete;

  // Creates the two ptys and links, starts the forwarding thread.
  Status Start();
  // Stops forwarding, closes the ptys and removes the links.
  void Stop();
  bool running() const { return thread_.joinable(); }

  // Writes raw bytes into what side A (or B) reads, as line noise would.
  void InjectToA(const std::vector<uint8_t>& bytes) { Inject(0, bytes); }
  void InjectToB(const std::vector<uint8_t>& bytes) { Inject(1, bytes); }

  const std::string& path_a() const { return paths_[0]; }
  const std::string& path_b() const { return paths_[1]; }
  uint64_t bytes_forwarded() const { return forwarded_; }
  uint64_t bytes_dropped() const { return dropped_; }

 private:
  void Inject(int side, const std::vector<uint8_t>& bytes);
  void Loop();
  void CloseAll();

  std::string paths_[2];
  std::string pts_[2];  // the pseudo-terminal each path links to, while we own the link
  int master_[2] = {-1, -1};
  int slave_keep_[2] = {-1, -1};  // held open so a client closing its end does not hang up the master
  int wake_[2] = {-1, -1};        // self-pipe to stop the thread
  std::mutex write_mutex_;
  std::thread thread_;
  std::atomic<uint64_t> forwarded_{0}, dropped_{0};
};

}  // namespace touchdown::link
