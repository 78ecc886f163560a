#include "modules/common/clock.h"

#include <chrono>

namespace touchdown {
namespace {
int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

WallClock::WallClock(Timestamp epoch, double rate) : epoch_(epoch), rate_(rate > 0 ? rate : 1.0), start_ns_(SteadyNs()) {}

int64_t WallClock::RunningNs() const {
  return (held_since_ns_ >= 0 ? held_since_ns_ : SteadyNs()) - start_ns_ - held_ns_;
}

Timestamp WallClock::Now() const {
  int64_t real;
  {
    std::lock_guard lock(state_mutex_);
    real = RunningNs();
  }
  return Timestamp{epoch_.ns + (rate_ == 1.0 ? real : static_cast<int64_t>(static_cast<double>(real) * rate_))};
}

bool WallClock::SleepUntil(Timestamp t) {
  std::unique_lock lock(mutex_);
  while (!shutdown_) {
    const int64_t remaining = t.ns - Now().ns;
    if (remaining <= 0) return true;
    if (held()) {
      cv_.wait(lock);  // Release (or Shutdown) notifies under mutex_: no wake-up is lost
    } else {
      cv_.wait_for(lock, std::chrono::nanoseconds(static_cast<int64_t>(static_cast<double>(remaining) / rate_) + 1));
    }
  }
  return false;
}

void WallClock::Hold() {
  std::lock_guard lock(state_mutex_);
  if (held_since_ns_ < 0) held_since_ns_ = SteadyNs();
}

void WallClock::Release() {
  {
    std::lock_guard lock(state_mutex_);
    if (held_since_ns_ < 0) return;
    held_ns_ += SteadyNs() - held_since_ns_;
    held_since_ns_ = -1;
  }
  std::lock_guard lock(mutex_);
  cv_.notify_all();
}

bool WallClock::held() const {
  std::lock_guard lock(state_mutex_);
  return held_since_ns_ >= 0;
}

void WallClock::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    shutdown_ = true;
  }
  cv_.notify_all();
}

SimulatedClock::SimulatedClock(Timestamp start, bool free_running)
    : now_(start), free_running_(free_running) {}

Timestamp SimulatedClock::Now() const {
  std::lock_guard lock(mutex_);
  return now_;
}

bool SimulatedClock::SleepUntil(Timestamp t) {
  std::unique_lock lock(mutex_);
  if (free_running_ && !shutdown_) {
    if (t > now_) now_ = t;
    cv_.notify_all();
    return true;
  }
  cv_.wait(lock, [&] { return shutdown_ || now_ >= t; });
  return !shutdown_;
}

void SimulatedClock::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    shutdown_ = true;
  }
  cv_.notify_all();
}

void SimulatedClock::Set(Timestamp t) {
  {
    std::lock_guard lock(mutex_);
    if (t > now_) now_ = t;
  }
  cv_.notify_all();
}

void SimulatedClock::Advance(double dt_s) {
  {
    std::lock_guard lock(mutex_);
    if (dt_s > 0) now_ = now_ + dt_s;
  }
  cv_.notify_all();
}

}  // namespace touchdown
