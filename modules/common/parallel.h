#pragma once
// ParallelFor: splits [begin, end) into contiguous chunks over `threads`
// threads (the caller's thread does the first chunk). threads <= 1 runs
// inline, so results never depend on the thread count when fn(i) writes only
// to slot i.

#include <algorithm>
#include <thread>
#include <vector>

namespace touchdown {

template <typename Fn>
void ParallelFor(int begin, int end, int threads, Fn&& fn) {
  const int n = end - begin;
  if (n <= 0) return;
  threads = std::clamp(threads, 1, n);
  if (threads == 1) {
    for (int i = begin; i < end; ++i) fn(i);
    return;
  }
  std::vector<std::thread> pool;
  const int chunk = (n + threads - 1) / threads;
  for (int t = 1; t < threads; ++t) {
    const int b = begin + t * chunk, e = std::min(end, b + chunk);
    if (b >= e) break;
    pool.emplace_back([&fn, b, e] {
      for (int i = b; i < e; ++i) fn(i);
    });
  }
  for (int i = begin; i < std::min(end, begin + chunk); ++i) fn(i);
  for (auto& th : pool) th.join();
}

// Threads to use for "0 = all cores".
inline int ResolveThreads(int requested) {
  if (requested > 0) return requested;
  return std::max(1u, std::thread::hardware_concurrency());
}

}  // namespace touchdown
