#pragma once
// Line plots drawn with OpenCV for the eval reports.

#include <string>
#include <utility>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace touchdown {

struct PlotSeries {
  std::string label;
  std::vector<std::pair<double, double>> points;
  cv::Scalar colour;
};
// A line plot with axes, ticks and a legend; log_y plots log10 of y.
cv::Mat LinePlot(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<PlotSeries>& series, bool log_y);

}  // namespace touchdown
