#include "modules/common/bounded_queue.h"

#include <atomic>
#include <future>
#include <numeric>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

TEST(BoundedQueue, DropOldestKeepsTheLatestAndCountsDrops) {
  BoundedQueue<int> q(3, Overflow::kDropOldest);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(q.Push(i));
  EXPECT_EQ(q.size(), 3u);
  EXPECT_EQ(q.dropped(), 7u);
  EXPECT_EQ(*q.Pop(), 7);
  EXPECT_EQ(*q.Pop(), 8);
  EXPECT_EQ(*q.Pop(), 9);
  EXPECT_FALSE(q.TryPop().has_value());
}

TEST(BoundedQueue, PushFailsAfterShutdownAndPopDrains) {
  BoundedQueue<int> q(4, Overflow::kBlock);
  ASSERT_TRUE(q.Push(1));
  ASSERT_TRUE(q.Push(2));
  q.Shutdown();
  EXPECT_FALSE(q.Push(3));
  EXPECT_EQ(*q.Pop(), 1);
  EXPECT_EQ(*q.Pop(), 2);
  EXPECT_FALSE(q.Pop().has_value());  // does not block after shutdown
}

TEST(BoundedQueue, ShutdownReleasesABlockedProducerAndConsumer) {
  BoundedQueue<int> full(1, Overflow::kBlock);
  ASSERT_TRUE(full.Push(0));
  auto producer = std::async(std::launch::async, [&] { return full.Push(1); });
  BoundedQueue<int> empty(1, Overflow::kBlock);
  auto consumer = std::async(std::launch::async, [&] { return empty.Pop(); });
  full.Shutdown();
  empty.Shutdown();
  EXPECT_FALSE(producer.get());
  EXPECT_FALSE(consumer.get().has_value());
}

TEST(BoundedQueue, BlockingQueueLosesNothingUnderConcurrentProducersAndConsumers) {
  constexpr int kProducers = 4, kConsumers = 3, kPerProducer = 5000;
  BoundedQueue<int> q(8, Overflow::kBlock);
  std::vector<std::thread> producers;
  for (int p = 0; p < kProducers; ++p) {
    producers.emplace_back([&q, p] {
      for (int i = 0; i < kPerProducer; ++i) ASSERT_TRUE(q.Push(p * kPerProducer + i));
    });
  }
  std::vector<std::future<std::vector<int>>> consumers;
  for (int c = 0; c < kConsumers; ++c) {
    consumers.push_back(std::async(std::launch::async, [&q] {
      std::vector<int> got;
      while (auto v = q.Pop()) got.push_back(*v);
      return got;
    }));
  }
  for (auto& t : producers) t.join();
  q.Shutdown();
  std::vector<int> all;
  for (auto& f : consumers) {
    auto got = f.get();
    // Each consumer sees each producer's items in order (FIFO).
    std::vector<int> last(kProducers, -1);
    for (int v : got) {
      EXPECT_GT(v, last[v / kPerProducer]);
      last[v / kPerProducer] = v;
    }
    all.insert(all.end(), got.begin(), got.end());
  }
  std::sort(all.begin(), all.end());
  std::vector<int> expected(kProducers * kPerProducer);
  std::iota(expected.begin(), expected.end(), 0);
  EXPECT_EQ(all, expected);
  EXPECT_EQ(q.dropped(), 0u);
}

TEST(BoundedQueue, DropOldestNeverExceedsCapacityUnderConcurrency) {
  BoundedQueue<int> q(5, Overflow::kDropOldest);
  std::atomic<int> popped{0};
  auto consumer = std::async(std::launch::async, [&] {
    while (auto v = q.Pop()) {
      EXPECT_LE(q.size(), 5u);
      ++popped;
    }
  });
  std::vector<std::thread> producers;
  for (int p = 0; p < 3; ++p) {
    producers.emplace_back([&] {
      for (int i = 0; i < 3000; ++i) q.Push(i);
    });
  }
  for (auto& t : producers) t.join();
  q.Shutdown();
  consumer.get();
  EXPECT_EQ(static_cast<size_t>(popped.load()) + q.dropped(), 9000u);
}

}  // namespace
}  // namespace touchdown
