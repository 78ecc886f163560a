#include "daemon/mission/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace touchdown {

std::string FormatFixed(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof(b), "%.*f", digits, v);
  return b;
}

void Json::Separate() {
  if (after_key_) {
    after_key_ = false;
    return;
  }
  if (!first_.empty()) {
    if (!first_.back()) out_ += ",";
    first_.back() = false;
  }
}
Json& Json::BeginObject() { Separate(); out_ += "{"; first_.push_back(true); return *this; }
Json& Json::EndObject() { out_ += "}"; first_.pop_back(); return *this; }
Json& Json::BeginArray() { Separate(); out_ += "["; first_.push_back(true); return *this; }
Json& Json::EndArray() { out_ += "]"; first_.pop_back(); return *this; }
Json& Json::Key(const std::string& k) {
  Separate();
  after_key_ = true;  // so Value(k) adds no separator of its own
  Value(k);
  out_ += ":";
  after_key_ = true;
  return *this;
}
Json& Json::Value(double v) {
  Separate();
  if (!std::isfinite(v)) {
    out_ += "null";
  } else {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.9g", v);
    out_ += buf;
  }
  return *this;
}
Json& Json::Value(bool b) {
  Separate();
  out_ += b ? "true" : "false";
  return *this;
}
Json& Json::Value(const std::string& s) {
  Separate();
  out_ += "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out_ += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out_ += buf;
      continue;
    }
    out_ += c;
  }
  out_ += "\"";
  return *this;
}

}  // namespace touchdown
