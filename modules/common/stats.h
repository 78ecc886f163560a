#pragma once
// Small order statistics shared across the tree (robust fits, gates, evals).

#include <algorithm>
#include <cstddef>
#include <vector>

namespace touchdown {

// The element of rank floor(q * n) (clamped to the last), found in O(n) by
// selection; q = 0.5 is the upper median for even n, the convention of every
// robust step here. `v` is taken by value; an empty vector gives `empty`.
template <typename T>
T Quantile(std::vector<T> v, double q, T empty = T{}) {
  if (v.empty()) return empty;
  size_t k = static_cast<size_t>(q * static_cast<double>(v.size()));
  if (k >= v.size()) k = v.size() - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

template <typename T>
T Median(std::vector<T> v, T empty = T{}) {
  return Quantile(std::move(v), 0.5, empty);
}

}  // namespace touchdown
