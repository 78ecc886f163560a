#include "daemon/eval/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace touchdown {

cv::Mat LinePlot(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<PlotSeries>& series, bool log_y) {
  const int W = 800, H = 520, l = 90, r = 30, t = 50, b = 70;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  auto ty = [&](double y) { return log_y ? std::log10(std::max(y, 1e-12)) : y; };
  for (const auto& s : series)
    for (const auto& [x, y] : s.points) {
      if (!std::isfinite(x) || !std::isfinite(y) || (log_y && y <= 0)) continue;
      x0 = std::min(x0, x); x1 = std::max(x1, x);
      y0 = std::min(y0, ty(y)); y1 = std::max(y1, ty(y));
    }
  if (x0 > x1) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
  if (x1 - x0 < 1e-9) x1 = x0 + 1;
  if (log_y) { y0 = std::floor(y0); y1 = std::ceil(y1); if (y1 - y0 < 1) y1 = y0 + 1; }
  else { const double pad = 0.05 * std::max(y1 - y0, 1e-9); y0 -= pad; y1 += pad; }
  auto px = [&](double x) { return l + (x - x0) / (x1 - x0) * (W - l - r); };
  auto py = [&](double y) { return H - b - (ty(y) - y0) / (y1 - y0) * (H - t - b); };
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  for (int k = 0; k <= 5; ++k) {
    const double xv = x0 + k * (x1 - x0) / 5;
    cv::line(img, {static_cast<int>(px(xv)), t}, {static_cast<int>(px(xv)), H - b}, grid);
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.0f", xv);
    cv::putText(img, buf, {static_cast<int>(px(xv)) - 15, H - b + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis);
  }
  const int yt = log_y ? static_cast<int>(y1 - y0) : 5;
  for (int k = 0; k <= yt; ++k) {
    const double lv = y0 + k * (y1 - y0) / yt;
    const int yy = static_cast<int>(H - b - (lv - y0) / (y1 - y0) * (H - t - b));
    cv::line(img, {l, yy}, {W - r, yy}, grid);
    char buf[32];
    if (log_y) std::snprintf(buf, sizeof(buf), "1e%d", static_cast<int>(std::lround(lv)));
    else std::snprintf(buf, sizeof(buf), "%.3g", lv);
    cv::putText(img, buf, {8, yy + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45, axis);
  }
  cv::rectangle(img, {l, t}, {W - r, H - b}, axis);
  cv::putText(img, title, {l, 30}, cv::FONT_HERSHEY_SIMPLEX, 0.65, {0, 0, 0}, 1);
  cv::putText(img, x_label, {W / 2 - 60, H - 25}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis);
  cv::putText(img, y_label, {8, t - 12}, cv::FONT_HERSHEY_SIMPLEX, 0.5, axis);
  int legend_y = t + 20;
  for (const auto& s : series) {
    std::vector<cv::Point> pts;
    for (const auto& [x, y] : s.points)
      if (std::isfinite(x) && std::isfinite(y) && (!log_y || y > 0)) pts.emplace_back(static_cast<int>(px(x)), static_cast<int>(py(y)));
    for (size_t k = 1; k < pts.size(); ++k) cv::line(img, pts[k - 1], pts[k], s.colour, 2, cv::LINE_AA);
    for (const auto& p : pts) cv::circle(img, p, 3, s.colour, -1, cv::LINE_AA);
    cv::line(img, {W - r - 250, legend_y - 5}, {W - r - 220, legend_y - 5}, s.colour, 2);
    cv::putText(img, s.label, {W - r - 210, legend_y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0});
    legend_y += 22;
  }
  return img;
}

}  // namespace touchdown
