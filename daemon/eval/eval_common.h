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

// What every eval starts from: the sequence, a pose for every frame (when a
// `poses` spec is given; LoadPoses), and the output directory, created.
struct EvalSequence {
  SequenceReader seq;
  std::vector<Rigid3d> poses;  // empty without a spec
};
StatusOr<EvalSequence> OpenEvalSequence(const std::string& sequence_dir, const std::string& poses, const std::string& out_dir);
// Frame k, undistorted with the sequence's camera when it has distortion.
StatusOr<cv::Mat> LoadUndistortedFrame(const SequenceReader& seq, size_t k);

}  // namespace touchdown
