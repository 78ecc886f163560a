#include "modules/tracking/feature_tracker.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "modules/common/image.h"

namespace touchdown::tracking {

Status TrackerOptions::Validate() const {
  if (max_features < 8 || max_features > 20000) return Status::Error("tracker.max_features must be in [8, 20000]");
  if (grid_cols < 1 || grid_rows < 1 || grid_cols > 64 || grid_rows > 64) return Status::Error("tracker grid must be 1..64 cells per side");
  if (!(min_distance_px >= 1)) return Status::Error("tracker.min_distance_px must be >= 1");
  if (!(quality_level > 0 && quality_level < 1)) return Status::Error("tracker.quality_level must be in (0, 1)");
  if (window_px < 5 || window_px > 101 || window_px % 2 == 0) return Status::Error("tracker.window_px must be odd in [5, 101]");
  if (pyramid_levels < 0 || pyramid_levels > 8) return Status::Error("tracker.pyramid_levels must be in [0, 8]");
  if (!(max_fb_error_px > 0)) return Status::Error("tracker.max_fb_error_px must be > 0");
  if (!(redetect_fraction > 0 && redetect_fraction <= 1)) return Status::Error("tracker.redetect_fraction must be in (0, 1]");
  if (!(border_px >= 0)) return Status::Error("tracker.border_px must be >= 0");
  return Status::Ok();
}

FeatureTracker::FeatureTracker(const TrackerOptions& options, const PinholeCamera& camera) : o_(options), camera_(camera) {}

void FeatureTracker::Reset() {
  prev_pyramid_.clear();
  prev_features_.clear();
}

void FeatureTracker::Detect(const cv::Mat& grey, std::vector<Observation>* kept, int* detected) {
  const int W = grey.cols, H = grey.rows;
  const double cw = static_cast<double>(W) / o_.grid_cols, ch = static_cast<double>(H) / o_.grid_rows;
  const int per_cell = std::max(1, o_.max_features / (o_.grid_cols * o_.grid_rows));
  std::vector<int> count(static_cast<size_t>(o_.grid_cols * o_.grid_rows), 0);
  auto cell_of = [&](const Eigen::Vector2d& p) {
    const int cx = std::clamp(static_cast<int>(p.x() / cw), 0, o_.grid_cols - 1);
    const int cy = std::clamp(static_cast<int>(p.y() / ch), 0, o_.grid_rows - 1);
    return cy * o_.grid_cols + cx;
  };
  cv::Mat mask(grey.size(), CV_8U, cv::Scalar(0));
  const int b = static_cast<int>(o_.border_px);
  mask(cv::Rect(b, b, std::max(1, W - 2 * b), std::max(1, H - 2 * b))).setTo(255);
  for (const Observation& f : *kept) {
    ++count[static_cast<size_t>(cell_of(f.px))];
    cv::circle(mask, cv::Point(static_cast<int>(std::lround(f.px.x())), static_cast<int>(std::lround(f.px.y()))),
               static_cast<int>(o_.min_distance_px), cv::Scalar(0), -1);
  }
  std::vector<cv::Point2f> corners;
  const int want = o_.max_features - static_cast<int>(kept->size());
  if (want <= 0) return;
  cv::goodFeaturesToTrack(grey, corners, std::min(4 * want, 4 * o_.max_features), o_.quality_level, o_.min_distance_px, mask, 5);
  // Fill the emptiest cells first: strongest corners in order, at most `per_cell` per cell.
  for (const cv::Point2f& c : corners) {
    if (static_cast<int>(kept->size()) >= o_.max_features) break;
    const Eigen::Vector2d p(c.x, c.y);
    int& n = count[static_cast<size_t>(cell_of(p))];
    if (n >= per_cell) continue;
    ++n;
    Observation f;
    f.track_id = next_id_++;
    f.px = p;
    f.xy = camera_.Unproject(p).head<2>();
    kept->push_back(f);
    ++*detected;
  }
}

StatusOr<TrackedFrame> FeatureTracker::Track(
    const cv::Mat& image, Timestamp t, const std::function<std::optional<Eigen::Vector2d>(uint64_t, const Eigen::Vector2d&)>& predict) {
  TD_RETURN_IF_ERROR(o_.Validate());
  TD_RETURN_IF_ERROR(ValidateMonoImage(image, camera_.width(), camera_.height()));
  cv::Mat grey;
  if (image.depth() == CV_16U) image.convertTo(grey, CV_8U, 1.0 / 257);
  else grey = image;
  TrackedFrame out;
  out.frame_index = frames_++;
  out.timestamp = t;
  std::vector<cv::Mat> pyramid;
  const cv::Size win(o_.window_px, o_.window_px);
  cv::buildOpticalFlowPyramid(grey, pyramid, win, o_.pyramid_levels);
  std::vector<Observation> kept;
  if (!prev_features_.empty()) {
    std::vector<cv::Point2f> p0, p1, back;
    for (const Observation& f : prev_features_) {
      p0.emplace_back(static_cast<float>(f.px.x()), static_cast<float>(f.px.y()));
      std::optional<Eigen::Vector2d> guess = predict ? predict(f.track_id, f.px) : std::nullopt;
      if (guess && !guess->allFinite()) guess.reset();
      p1.emplace_back(guess ? cv::Point2f(static_cast<float>(guess->x()), static_cast<float>(guess->y())) : p0.back());
    }
    std::vector<uchar> st, st_back;
    std::vector<float> err;
    const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
    cv::calcOpticalFlowPyrLK(prev_pyramid_, pyramid, p0, p1, st, err, win, o_.pyramid_levels, term, cv::OPTFLOW_USE_INITIAL_FLOW);
    back = p0;
    cv::calcOpticalFlowPyrLK(pyramid, prev_pyramid_, p1, back, st_back, err, win, o_.pyramid_levels, term, cv::OPTFLOW_USE_INITIAL_FLOW);
    for (size_t i = 0; i < p0.size(); ++i) {
      const Eigen::Vector2d q(p1[i].x, p1[i].y);
      const bool inside = q.x() >= o_.border_px && q.y() >= o_.border_px && q.x() < grey.cols - o_.border_px &&
                          q.y() < grey.rows - o_.border_px;
      const double fb = std::hypot(back[i].x - p0[i].x, back[i].y - p0[i].y);
      if (!st[i] || !st_back[i] || !inside || !(fb <= o_.max_fb_error_px)) {
        ++out.lost;
        continue;
      }
      Observation f = prev_features_[i];
      f.px = q;
      f.xy = camera_.Unproject(q).head<2>();
      ++f.age;
      kept.push_back(f);
      ++out.tracked;
    }
  }
  if (kept.size() < static_cast<size_t>(o_.redetect_fraction * o_.max_features)) Detect(grey, &kept, &out.detected);
  out.features = kept;
  prev_features_ = std::move(kept);
  prev_pyramid_ = std::move(pyramid);
  return out;
}

void FeatureRepository::Add(const TrackedFrame& f) {
  for (const Observation& o : f.features) tracks_[o.track_id].observations.emplace_back(f.frame_index, o);
}

void FeatureRepository::DropBefore(uint64_t frame_index) {
  for (auto it = tracks_.begin(); it != tracks_.end();) {
    if (it->second.observations.empty() || it->second.observations.back().first < frame_index) it = tracks_.erase(it);
    else ++it;
  }
}

}  // namespace touchdown::tracking
