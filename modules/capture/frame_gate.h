#pragma once
// The frame-quality gate before tracking (issue 25): a frame that cannot
// carry terrain information (black, blown out, or without contrast: a lens
// cap, a sensor glitch, a frame of the wrong exposure) is skipped and
// counted by cause before it reaches the tracker, the stamper or any RMFPP
// reference, whose recursive state one such frame would poison.

#include <cstdint>

#include <opencv2/core/mat.hpp>

#include "modules/common/status.h"

namespace touchdown::capture {

struct FrameGateOptions {
  bool enabled = true;
  // Levels are fractions of full scale (255 or 65535).
  double dark_level = 0.02;            // a pixel at or below this is dark
  double max_dark_fraction = 0.9;      // more dark pixels than this: "dark" (a black frame)
  double saturated_level = 0.98;       // a pixel at or above this is saturated
  double max_saturated_fraction = 0.5; // more saturated pixels than this: "saturated"
  // The 5th-95th percentile spread in 8-bit grey levels; less: "no contrast"
  // (a uniform frame: a frozen or blanked sensor, fog, a lens cap that
  // leaks). Terrain at any exposure the tracker can use spans tens of levels.
  double min_contrast_grey = 3.0;
  Status Validate() const;
};

enum class FrameFault { kNone, kDark, kSaturated, kNoContrast };
const char* FrameFaultName(FrameFault f);  // "dark", "saturated", "no contrast" ("ok" for kNone)

// The statistics the gate judges, from a subsample (every 4th pixel of
// every 4th row: 19 k samples at 640 x 480, about 0.1 ms).
struct FrameLevels {
  double dark_fraction = 0, saturated_fraction = 0;
  double p5_grey = 0, p95_grey = 0;  // in 8-bit grey levels
};
// `image`: CV_8UC1 or CV_16UC1, non-empty (ValidateMonoImage).
FrameLevels MeasureFrameLevels(const cv::Mat& image, const FrameGateOptions& options);
FrameFault CheckFrame(const cv::Mat& image, const FrameGateOptions& options);

}  // namespace touchdown::capture
