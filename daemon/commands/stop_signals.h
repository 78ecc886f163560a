#pragma once
// The one signal-handling pattern of both tools: SIGINT and SIGTERM are
// blocked in every thread (so no stage thread is ever interrupted) and
// waited for by one thread, which sets the stop flag the run polls.
// Construct it before starting any other thread: threads inherit the mask.

#include <atomic>
#include <string>
#include <thread>

namespace touchdown {

class StopSignals {
 public:
  // `who` names the tool in the log line; `doing` says what stopping does.
  StopSignals(std::string who, std::string doing = "stopping");
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

  const std::atomic<bool>& flag() const { return stop_; }

 private:
  std::atomic<bool> stop_{false}, finished_{false};
  std::thread waiter_;
};

}  // namespace touchdown
