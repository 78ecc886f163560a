#include "modules/capture/frame_gate.h"

#include <array>
#include <cmath>
#include <sstream>

namespace touchdown::capture {

Status FrameGateOptions::Validate() const {
  std::ostringstream e;
  auto frac = [](double v) { return std::isfinite(v) && v >= 0 && v <= 1; };
  if (!frac(dark_level)) e << "frame_gate.dark_level must be in [0, 1]";
  else if (!frac(max_dark_fraction)) e << "frame_gate.max_dark_fraction must be in [0, 1]";
  else if (!frac(saturated_level) || !(saturated_level > dark_level)) e << "frame_gate.saturated_level must be in (dark_level, 1]";
  else if (!frac(max_saturated_fraction)) e << "frame_gate.max_saturated_fraction must be in [0, 1]";
  else if (!(std::isfinite(min_contrast_grey) && min_contrast_grey >= 0 && min_contrast_grey < 255)) {
    e << "frame_gate.min_contrast_grey must be in [0, 255)";
  }
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

const char* FrameFaultName(FrameFault f) {
  switch (f) {
    case FrameFault::kNone: return "ok";
    case FrameFault::kDark: return "dark";
    case FrameFault::kSaturated: return "saturated";
    case FrameFault::kNoContrast: return "no contrast";
  }
  return "?";
}

FrameLevels MeasureFrameLevels(const cv::Mat& image, const FrameGateOptions& o) {
  const bool wide = image.depth() == CV_16U;
  const double full = wide ? 65535.0 : 255.0;
  const double dark = o.dark_level * full, sat = o.saturated_level * full;
  std::array<uint32_t, 256> hist{};  // 8-bit grey levels
  uint64_t n = 0, n_dark = 0, n_sat = 0;
  for (int v = 0; v < image.rows; v += 4) {
    for (int u = 0; u < image.cols; u += 4) {
      const double x = wide ? image.at<uint16_t>(v, u) : image.at<uint8_t>(v, u);
      n_dark += x <= dark;
      n_sat += x >= sat;
      ++hist[wide ? static_cast<int>(x / 257.0 + 0.5) : static_cast<int>(x)];
      ++n;
    }
  }
  FrameLevels l;
  if (n == 0) return l;
  l.dark_fraction = static_cast<double>(n_dark) / n;
  l.saturated_fraction = static_cast<double>(n_sat) / n;
  auto quantile = [&](double q) {
    const double target = q * static_cast<double>(n);
    double cum = 0;
    for (int b = 0; b < 256; ++b) {
      cum += hist[b];
      if (cum >= target) return static_cast<double>(b);
    }
    return 255.0;
  };
  l.p5_grey = quantile(0.05);
  l.p95_grey = quantile(0.95);
  return l;
}

FrameFault CheckFrame(const cv::Mat& image, const FrameGateOptions& o) {
  if (!o.enabled) return FrameFault::kNone;
  const FrameLevels l = MeasureFrameLevels(image, o);
  if (l.dark_fraction > o.max_dark_fraction) return FrameFault::kDark;
  if (l.saturated_fraction > o.max_saturated_fraction) return FrameFault::kSaturated;
  if (l.p95_grey - l.p5_grey < o.min_contrast_grey) return FrameFault::kNoContrast;
  return FrameFault::kNone;
}

}  // namespace touchdown::capture
