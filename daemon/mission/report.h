#pragma once
// The JSON writer of every report (replay, missions, evals, the monitor).

#include <string>
#include <utility>
#include <vector>

namespace touchdown {

// `v` with `digits` decimals ("%.*f"): the figures of reports' text lines and tables.
std::string FormatFixed(double v, int digits);

// Minimal streaming JSON writer (objects, arrays, numbers, strings).
class Json {
 public:
  Json& BeginObject();
  Json& EndObject();
  Json& BeginArray();
  Json& EndArray();
  Json& Key(const std::string& k);
  Json& Value(double v);  // non-finite values are written as null
  Json& Value(int v) { return Value(static_cast<double>(v)); }
  Json& Value(const std::string& s);
  Json& Value(bool b);
  const std::string& str() const { return out_; }

 private:
  void Separate();
  std::string out_;
  std::vector<bool> first_;
  bool after_key_ = false;
};

}  // namespace touchdown
