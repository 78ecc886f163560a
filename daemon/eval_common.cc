#include "daemon/eval_common.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>

namespace touchdown {

StatusOr<std::vector<Rigid3d>> LoadPoses(const SequenceReader& seq, const std::string& spec) {
  const size_t F = seq.frames().size();
  std::vector<Rigid3d> poses(F);
  if (spec == "truth") {
    if (!seq.has_truth()) return Status::Error(seq.dir() + ": --poses truth needs truth/poses.tum");
    for (size_t k = 0; k < F; ++k) poses[k] = seq.truth_poses()[k].world_from_cam;
    return poses;
  }
  auto tum = ReadTum(spec);
  if (!tum.ok()) return tum.status();
  for (size_t k = 0; k < F; ++k) {
    const Timestamp t = seq.frames()[k].timestamp;
    const auto it = std::min_element(tum->begin(), tum->end(), [&](const StampedPose& a, const StampedPose& b) {
      return std::abs(a.timestamp - t) < std::abs(b.timestamp - t);
    });
    if (it == tum->end() || std::abs(it->timestamp - t) > 1e-3) {
      return Status::Error(spec + ": no pose within 1 ms of frame " + std::to_string(seq.frames()[k].index));
    }
    poses[k] = it->world_from_cam;
  }
  return poses;
}

cv::Mat UndistortImage(const cv::Mat& image, const PinholeCamera& cam) {
  if (cam.distortion().IsZero()) return image;
  cv::Mat Kc(3, 3, CV_64F), und;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Kc.at<double>(r, c) = cam.K()(r, c);
  const Distortion& d = cam.distortion();
  cv::undistort(image, und, Kc, cv::Mat(std::vector<double>{d.k1, d.k2, d.p1, d.p2, d.k3}));
  return und;
}

StatusOr<cv::Mat> LoadUndistortedFrame(const SequenceReader& seq, size_t k) {
  auto f = seq.ReadFrame(k);
  if (!f.ok()) return f.status();
  return UndistortImage(f->image, seq.camera().camera);
}

}  // namespace touchdown
