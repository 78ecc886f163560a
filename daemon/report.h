#pragma once
// Small helpers for eval reports: a JSON writer and line plots drawn with OpenCV.

#include <string>
#include <utility>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace touchdown {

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

struct PlotSeries {
  std::string label;
  std::vector<std::pair<double, double>> points;
  cv::Scalar colour;
};
// A line plot with axes, ticks and a legend; log_y plots log10 of y.
cv::Mat LinePlot(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<PlotSeries>& series, bool log_y);

}  // namespace touchdown
