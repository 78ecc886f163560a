#pragma once
// Status and StatusOr<T>: how bad config and bad input are reported. A Status
// carries a message that names the thing that is wrong (file, key, value).

#include <cstdio>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>

namespace touchdown {

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  static Status Ok() { return Status(); }
  static Status Error(std::string message) { return Status(std::move(message), false); }

  bool ok() const { return ok_; }
  const std::string& message() const { return message_; }
  // Prefixes the message with context ("camera.yaml: " + message).
  Status WithContext(const std::string& context) const {
    return ok_ ? *this : Error(context + ": " + message_);
  }

 private:
  Status(std::string message, bool ok) : ok_(ok), message_(std::move(message)) {}
  bool ok_ = true;
  std::string message_;
};

template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT(runtime/explicit)
  StatusOr(Status status) : value_(std::move(status)) {  // NOLINT(runtime/explicit)
    if (std::get<Status>(value_).ok()) value_ = Status::Error("StatusOr built from an OK status");
  }
  bool ok() const { return std::holds_alternative<T>(value_); }
  Status status() const { return ok() ? Status::Ok() : std::get<Status>(value_); }
  const T& value() const& { return std::get<T>(value_); }
  T& value() & { return std::get<T>(value_); }
  T&& value() && { return std::get<T>(std::move(value_)); }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  std::variant<T, Status> value_;
};

// ", got VALUE" for a validation message: every message names the field,
// the rule and the value it was given ("window.max_iterations must be in
// [1, 100], got 0").
template <typename T>
std::string Got(T v) {
  char b[48];
  if constexpr (std::is_same_v<T, bool>) {
    std::snprintf(b, sizeof b, ", got %s", v ? "true" : "false");
  } else if constexpr (std::is_floating_point_v<T>) {
    std::snprintf(b, sizeof b, ", got %.10g", static_cast<double>(v));
  } else if constexpr (std::is_signed_v<T>) {
    std::snprintf(b, sizeof b, ", got %lld", static_cast<long long>(v));
  } else {
    std::snprintf(b, sizeof b, ", got %llu", static_cast<unsigned long long>(v));
  }
  return b;
}

// The range check most numeric options need: OK when lo < v <= hi (a NaN
// fails), else "KEY must be in (LO, HI], got V".
inline Status InRange(const std::string& key, double v, double lo_exclusive, double hi) {
  if (v > lo_exclusive && v <= hi) return Status::Ok();
  char b[96];
  std::snprintf(b, sizeof b, " must be in (%.10g, %.10g]", lo_exclusive, hi);
  return Status::Error(key + b + Got(v));
}

}  // namespace touchdown

#define TD_RETURN_IF_ERROR(expr)            \
  do {                                      \
    ::touchdown::Status td_status_ = (expr); \
    if (!td_status_.ok()) return td_status_; \
  } while (0)
