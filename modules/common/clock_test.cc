#include "modules/common/clock.h"

#include <chrono>
#include <atomic>
#include <future>
#include <thread>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

TEST(Timestamp, SecondsRoundTripAndArithmetic) {
  const Timestamp t = Timestamp::FromSeconds(12.345678901);
  EXPECT_EQ(t.ns, 12345678901);
  EXPECT_NEAR(t.seconds(), 12.345678901, 1e-12);
  EXPECT_NEAR((t + 0.5) - t, 0.5, 1e-12);
  EXPECT_LT(t, t + 1e-9);
  EXPECT_EQ(Timestamp::FromSeconds(-1.5).ns, -1500000000);
}

TEST(SimulatedClock, SleepUntilWaitsForAdvance) {
  SimulatedClock clock(Timestamp::FromSeconds(1.0));
  auto sleeper = std::async(std::launch::async, [&] { return clock.SleepUntil(Timestamp::FromSeconds(5.0)); });
  clock.Advance(2.0);
  clock.Set(Timestamp::FromSeconds(5.0));
  EXPECT_TRUE(sleeper.get());
  EXPECT_EQ(clock.Now(), Timestamp::FromSeconds(5.0));
}

TEST(SimulatedClock, NeverMovesBackward) {
  SimulatedClock clock(Timestamp::FromSeconds(3.0));
  clock.Set(Timestamp::FromSeconds(1.0));
  clock.Advance(-2.0);
  EXPECT_EQ(clock.Now(), Timestamp::FromSeconds(3.0));
}

TEST(SimulatedClock, FreeRunningJumpsForward) {
  SimulatedClock clock({}, /*free_running=*/true);
  EXPECT_TRUE(clock.SleepUntil(Timestamp::FromSeconds(100.0)));
  EXPECT_EQ(clock.Now(), Timestamp::FromSeconds(100.0));
}

TEST(SimulatedClock, ShutdownWakesSleepers) {
  SimulatedClock clock;
  auto sleeper = std::async(std::launch::async, [&] { return clock.SleepUntil(Timestamp::FromSeconds(1e6)); });
  clock.Shutdown();
  EXPECT_FALSE(sleeper.get());
}

TEST(WallClock, IsMonotonicAndShutdownWakesSleepers) {
  WallClock clock(Timestamp::FromSeconds(1000.0));
  const Timestamp a = clock.Now();
  const Timestamp b = clock.Now();
  EXPECT_LE(a, b);
  EXPECT_GE(a.seconds(), 1000.0);
  EXPECT_TRUE(clock.SleepUntil(a));  // already past: returns at once
  auto sleeper = std::async(std::launch::async, [&] { return clock.SleepUntil(a + 3600.0); });
  clock.Shutdown();
  EXPECT_FALSE(sleeper.get());
}

TEST(WallClock, RateRunsItFasterThanRealTime) {
  WallClock clock({}, 50.0);
  const auto real0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(clock.SleepUntil(clock.Now() + 2.0));  // 2 s of clock time ...
  const double real = std::chrono::duration<double>(std::chrono::steady_clock::now() - real0).count();
  EXPECT_GE(real, 2.0 / 50 * 0.9);  // ... is 40 ms of real time (upper bound left to the scheduler)
}

TEST(WallClock, HeldItStandsStillAndItsSleepersWaitForTheRelease) {
  WallClock clock({}, 100.0);
  clock.Hold();
  EXPECT_TRUE(clock.held());
  const Timestamp at_hold = clock.Now();
  std::atomic<bool> woke{false};
  auto sleeper = std::async(std::launch::async, [&] {
    const bool ok = clock.SleepUntil(at_hold + 0.5);  // 5 ms of real time, were it running
    woke = true;
    return ok;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // ten times that, held
  EXPECT_EQ(clock.Now(), at_hold);
  EXPECT_FALSE(woke.load());
  clock.Release();
  EXPECT_FALSE(clock.held());
  EXPECT_TRUE(sleeper.get());
  // It goes on from where it stood: the 50 ms held are not in it.
  EXPECT_LT(clock.Now() - at_hold, 4.5);  // 5.0 if the hold had counted
  EXPECT_GE(clock.Now(), at_hold + 0.5);
}

TEST(WallClock, ShutdownWakesSleepersOfAHeldClock) {
  WallClock clock;
  clock.Hold();
  auto sleeper = std::async(std::launch::async, [&] { return clock.SleepUntil(clock.Now() + 1.0); });
  clock.Shutdown();
  EXPECT_FALSE(sleeper.get());
}

}  // namespace
}  // namespace touchdown
