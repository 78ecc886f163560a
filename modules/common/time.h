#pragma once
// Timestamps: sensor time in integer nanoseconds (no drift from float
// accumulation), with conversions to seconds for the maths.

#include <cmath>
#include <cstdint>

namespace touchdown {

struct Timestamp {
  int64_t ns = 0;

  // The seconds a Timestamp holds: int64 nanoseconds span +-292 years; files
  // are checked against this (ValidSeconds) before they are converted.
  static constexpr double kMaxSeconds = 9.2e9;
  static constexpr bool ValidSeconds(double s) { return s >= -kMaxSeconds && s <= kMaxSeconds; }  // false for NaN
  // Out of range (or NaN) saturates (NaN to 0) rather than overflowing.
  static constexpr Timestamp FromSeconds(double s) {
    if (!(s == s)) return Timestamp{0};
    if (s > kMaxSeconds) s = kMaxSeconds;
    if (s < -kMaxSeconds) s = -kMaxSeconds;
    return Timestamp{static_cast<int64_t>(s * 1e9 + (s >= 0 ? 0.5 : -0.5))};
  }
  static constexpr Timestamp FromNanoseconds(int64_t n) { return Timestamp{n}; }
  constexpr double seconds() const { return static_cast<double>(ns) * 1e-9; }

  friend constexpr auto operator<=>(const Timestamp&, const Timestamp&) = default;
  friend constexpr Timestamp operator+(Timestamp t, double dt_s) {
    return Timestamp{t.ns + FromSeconds(dt_s).ns};
  }
  // Difference in seconds.
  friend constexpr double operator-(Timestamp a, Timestamp b) {
    return static_cast<double>(a.ns - b.ns) * 1e-9;
  }
};

}  // namespace touchdown
