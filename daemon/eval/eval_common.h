#pragma once
// Shared by the eval commands: poses for every frame and undistorted frames
// (modules/capture/undistort.h).

#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "modules/capture/sequence.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown {

// "truth" (truth/poses.tum) or a TUM file matched to frames by time stamp within 1 ms.
StatusOr<std::vector<Rigid3d>> LoadPoses(const SequenceReader& seq, const std::string& spec);
// Frame k, undistorted with the sequence's camera when it has distortion.
StatusOr<cv::Mat> LoadUndistortedFrame(const SequenceReader& seq, size_t k);

}  // namespace touchdown
