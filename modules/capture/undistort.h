#pragma once
// Frames as a distortion-free camera with the same K sees them: what RMFPP,
// the plane sweep and the stereo peers take (they model a pinhole camera).

#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"

namespace touchdown {

// A copy-free pass-through when the camera has no distortion.
cv::Mat UndistortImage(const cv::Mat& image, const PinholeCamera& camera);

}  // namespace touchdown
