#include "modules/tracking/sift_tracks.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>

#include "modules/common/image.h"

namespace touchdown::tracking {

Status SiftOptions::Validate() const {
  if (max_features < 50 || max_features > 100000) return Status::Error("sift.max_features must be in [50, 100000]" + Got(max_features));
  if (!(ratio > 0 && ratio < 1)) return Status::Error("sift.ratio must be in (0, 1)" + Got(ratio));
  if (!(ransac_px > 0)) return Status::Error("sift.ransac_px must be > 0" + Got(ransac_px));
  return Status::Ok();
}

struct SiftTracker::Impl {
  cv::Ptr<cv::SIFT> sift;
  cv::BFMatcher matcher{cv::NORM_L2};
  std::vector<cv::KeyPoint> kp;
  cv::Mat desc;
  std::vector<uint64_t> ids;
  std::vector<int> ages;
  uint64_t next_id = 1, frames = 0;
};

SiftTracker::SiftTracker(const SiftOptions& options, const PinholeCamera& camera)
    : o_(options), camera_(camera), impl_(std::make_unique<Impl>()) {
  impl_->sift = cv::SIFT::create(o_.max_features);
}
SiftTracker::~SiftTracker() = default;

StatusOr<TrackedFrame> SiftTracker::Track(const cv::Mat& image, Timestamp t) {
  TD_RETURN_IF_ERROR(o_.Validate());
  TD_RETURN_IF_ERROR(ValidateMonoImage(image, camera_.width(), camera_.height()));
  cv::Mat grey;
  if (image.depth() == CV_16U) image.convertTo(grey, CV_8U, 1.0 / 257);
  else grey = image;
  std::vector<cv::KeyPoint> kp;
  cv::Mat desc;
  impl_->sift->detectAndCompute(grey, cv::noArray(), kp, desc);
  TrackedFrame out;
  out.frame_index = impl_->frames++;
  out.timestamp = t;
  std::vector<uint64_t> ids(kp.size(), 0);
  std::vector<int> ages(kp.size(), 0);
  if (!impl_->kp.empty() && !kp.empty()) {
    std::vector<std::vector<cv::DMatch>> fwd, bwd;
    impl_->matcher.knnMatch(impl_->desc, desc, fwd, 2);
    impl_->matcher.knnMatch(desc, impl_->desc, bwd, 1);
    std::vector<cv::Point2f> a, b;
    std::vector<std::pair<int, int>> pairs;
    for (const auto& m : fwd) {
      if (m.size() < 2 || m[0].distance > o_.ratio * m[1].distance) continue;
      const int q = m[0].queryIdx, r = m[0].trainIdx;
      if (bwd[static_cast<size_t>(r)].empty() || bwd[static_cast<size_t>(r)][0].trainIdx != q) continue;  // mutual
      a.push_back(impl_->kp[static_cast<size_t>(q)].pt);
      b.push_back(kp[static_cast<size_t>(r)].pt);
      pairs.emplace_back(q, r);
    }
    std::vector<uchar> inl(pairs.size(), 1);
    if (pairs.size() >= 8) cv::findFundamentalMat(a, b, cv::FM_RANSAC, o_.ransac_px, 0.999, inl);
    for (size_t i = 0; i < pairs.size(); ++i) {
      if (!inl[i]) continue;
      ids[static_cast<size_t>(pairs[i].second)] = impl_->ids[static_cast<size_t>(pairs[i].first)];
      ages[static_cast<size_t>(pairs[i].second)] = impl_->ages[static_cast<size_t>(pairs[i].first)] + 1;
      ++out.tracked;
    }
    out.lost = static_cast<int>(impl_->kp.size()) - out.tracked;
  }
  for (size_t i = 0; i < kp.size(); ++i) {
    if (ids[i] == 0) {
      ids[i] = impl_->next_id++;
      ++out.detected;
    }
    Observation o;
    o.track_id = ids[i];
    o.px = Eigen::Vector2d(kp[i].pt.x, kp[i].pt.y);
    o.xy = camera_.Unproject(o.px).head<2>();
    o.age = ages[i];
    out.features.push_back(o);
  }
  impl_->kp = std::move(kp);
  impl_->desc = desc;
  impl_->ids = std::move(ids);
  impl_->ages = std::move(ages);
  return out;
}

}  // namespace touchdown::tracking
