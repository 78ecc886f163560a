#include "modules/capture/undistort.h"

#include <vector>

#include <opencv2/calib3d.hpp>

namespace touchdown {

cv::Mat UndistortImage(const cv::Mat& image, const PinholeCamera& cam) {
  if (cam.distortion().IsZero()) return image;
  cv::Mat Kc(3, 3, CV_64F), und;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Kc.at<double>(r, c) = cam.K()(r, c);
  const Distortion& d = cam.distortion();
  cv::undistort(image, und, Kc, cv::Mat(std::vector<double>{d.k1, d.k2, d.p1, d.p2, d.k3}));
  return und;
}

}  // namespace touchdown
