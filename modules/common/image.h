#pragma once
// Image types that cross stage boundaries. Frames are mono, 8- or 16-bit
// (CV_8UC1 / CV_16UC1), stamped with the sensor time and a sequence number.

#include <cstdint>
#include <memory>

#include <opencv2/core/mat.hpp>

#include "modules/common/status.h"
#include "modules/common/time.h"

namespace touchdown {

struct Frame {
  uint64_t sequence = 0;  // index in the stream, strictly increasing
  Timestamp timestamp;    // sensor (exposure) time
  cv::Mat image;          // CV_8UC1 or CV_16UC1
};
using FramePtr = std::shared_ptr<const Frame>;

// OK when `image` is non-empty, single-channel 8- or 16-bit and, if
// expected_width/height > 0, of that size.
Status ValidateMonoImage(const cv::Mat& image, int expected_width = 0, int expected_height = 0);

// Converts an 8- or 16-bit mono image to float grey levels in 8-bit units
// (a 16-bit image is scaled by 1/257).
cv::Mat ToFloatGrey(const cv::Mat& image);

}  // namespace touchdown
