#pragma once
// Offline feature tracks (DESIGN §6, seed §2.3): SIFT keypoints matched
// between consecutive frames (ratio test, mutual best, epipolar RANSAC),
// chained into tracks with ids. Same output as the online tracker.

#include "modules/tracking/feature_tracker.h"

namespace touchdown::tracking {

struct SiftOptions {
  int max_features = 1500;
  double ratio = 0.8;            // Lowe's ratio test
  double ransac_px = 1.5;        // fundamental-matrix inlier threshold
  Status Validate() const;
};

class SiftTracker {
 public:
  SiftTracker(const SiftOptions& options, const PinholeCamera& camera);
  ~SiftTracker();
  StatusOr<TrackedFrame> Track(const cv::Mat& image, Timestamp t);

 private:
  struct Impl;
  SiftOptions o_;
  PinholeCamera camera_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace touchdown::tracking
