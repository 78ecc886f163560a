#pragma once
// The peer a user would pick instead of RMFPP: OpenCV StereoSGBM on a pair
// rectified with the known poses, its disparities turned back into depth
// along the reference camera's optical axis at every reference pixel.

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::depth {

struct SgbmOptions {
  int block_size = 5;
  double min_depth_factor = 0.6;  // disparity search covers [min, max] x expected depth
  double max_depth_factor = 1.6;
  int max_disparities = 512;      // cap on the search range (time and memory)
  Status Validate() const;
};

struct SgbmDepth {
  cv::Mat depth;          // CV_32F [m] along the reference optical axis; NaN where no disparity
  double ms = 0;          // SGBM compute time (rectification excluded)
  double baseline_m = 0;
};

StatusOr<SgbmDepth> SgbmDepthFromPair(const cv::Mat& reference, const Rigid3d& world_from_ref, const cv::Mat& other,
                                      const Rigid3d& world_from_other, const Eigen::Matrix3d& K, double expected_depth_m,
                                      const SgbmOptions& options);

}  // namespace touchdown::depth
