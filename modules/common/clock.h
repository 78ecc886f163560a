#pragma once
// Clock injected into every stage: WallClock in flight mode, SimulatedClock in
// sim/replay so runs are deterministic and can go faster than real time.

#include <condition_variable>
#include <mutex>

#include "modules/common/time.h"

namespace touchdown {

class Clock {
 public:
  virtual ~Clock() = default;
  virtual Timestamp Now() const = 0;
  // Blocks until Now() >= t. Returns false if the clock was shut down first.
  virtual bool SleepUntil(Timestamp t) = 0;
  // Wakes every sleeper; later SleepUntil calls return false at once.
  virtual void Shutdown() = 0;
};

// Monotonic wall time (steady_clock), in seconds since the clock was created
// plus `epoch`, so timestamps look like sensor times. `rate` > 1 runs it
// faster than real time (a closed-loop simulation shared by several threads
// or processes that each sleep on it), 1 in flight.
//
// A simulation may Hold the clock (Now() stands still, sleepers keep
// sleeping) while it waits for a slow consumer, and Release it to go on from
// where it stood: simulated time then runs no faster than the consumer
// (touchdownd sim's pace_to_pipeline). Never held in flight.
class WallClock final : public Clock {
 public:
  explicit WallClock(Timestamp epoch = {}, double rate = 1.0);
  Timestamp Now() const override;
  bool SleepUntil(Timestamp t) override;
  void Shutdown() override;
  void Hold();     // no-op when already held
  void Release();  // no-op when not held
  bool held() const;

 private:
  int64_t RunningNs() const;  // real ns the clock has run (held spans excluded); under state_mutex_

  Timestamp epoch_;
  double rate_;
  int64_t start_ns_;
  mutable std::mutex state_mutex_;  // held_since_ns_, held_ns_
  int64_t held_since_ns_ = -1;      // steady ns when held; -1: running
  int64_t held_ns_ = 0;             // total real ns spent held before
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool shutdown_ = false;
};

// Time that moves only when told to. SleepUntil waits for another thread to
// Advance/Set past the target; in "free running" mode (as fast as possible)
// a SleepUntil jumps the clock forward instead of waiting.
class SimulatedClock final : public Clock {
 public:
  explicit SimulatedClock(Timestamp start = {}, bool free_running = false);
  Timestamp Now() const override;
  bool SleepUntil(Timestamp t) override;
  void Shutdown() override;

  // Moves time forward (never backward: an earlier t is ignored).
  void Set(Timestamp t);
  void Advance(double dt_s);

 private:
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  Timestamp now_;
  bool free_running_;
  bool shutdown_ = false;
};

}  // namespace touchdown
