#include "modules/tracking/feature_tracker.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "modules/common/image.h"

namespace touchdown::tracking {

namespace {

// The rotation and translation (unit scale) that best map points a onto b
// in image coordinates, over the pairs `use` marks (all when empty).
struct Turn {
  double theta = 0;
  Eigen::Matrix2d R = Eigen::Matrix2d::Identity();
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  int pairs = 0;
  double deg() const { return std::abs(theta) * 180 / M_PI; }
  cv::Mat Affine() const { return (cv::Mat_<double>(2, 3) << R(0, 0), R(0, 1), t.x(), R(1, 0), R(1, 1), t.y()); }
  cv::Point2f Apply(const cv::Point2f& p) const {
    const Eigen::Vector2d q = R * Eigen::Vector2d(p.x, p.y) + t;
    return cv::Point2f(static_cast<float>(q.x()), static_cast<float>(q.y()));
  }
};

Turn FitTurn(const std::vector<cv::Point2f>& a, const std::vector<cv::Point2f>& b, const std::vector<bool>& use = {}) {
  Turn out;
  Eigen::Vector2d ma = Eigen::Vector2d::Zero(), mb = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < a.size(); ++i) {
    if (!use.empty() && !use[i]) continue;
    ma += Eigen::Vector2d(a[i].x, a[i].y);
    mb += Eigen::Vector2d(b[i].x, b[i].y);
    ++out.pairs;
  }
  if (out.pairs < 3) return out;
  ma /= out.pairs;
  mb /= out.pairs;
  double sc = 0, ss = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!use.empty() && !use[i]) continue;
    const Eigen::Vector2d u = Eigen::Vector2d(a[i].x, a[i].y) - ma, v = Eigen::Vector2d(b[i].x, b[i].y) - mb;
    sc += u.dot(v);
    ss += u.x() * v.y() - u.y() * v.x();
  }
  out.theta = std::atan2(ss, sc);
  out.R = Eigen::Rotation2Dd(out.theta).toRotationMatrix();
  out.t = mb - out.R * ma;
  return out;
}

}  // namespace

Status TrackerOptions::Validate() const {
  if (max_features < 8 || max_features > 20000) return Status::Error("tracker.max_features must be in [8, 20000]" + Got(max_features));
  if (grid_cols < 1 || grid_rows < 1 || grid_cols > 64 || grid_rows > 64) return Status::Error("tracker grid must be 1..64 cells per side, got " + std::to_string(grid_cols) + " x " + std::to_string(grid_rows));
  if (!(min_distance_px >= 1)) return Status::Error("tracker.min_distance_px must be >= 1" + Got(min_distance_px));
  if (!(quality_level > 0 && quality_level < 1)) return Status::Error("tracker.quality_level must be in (0, 1)" + Got(quality_level));
  if (window_px < 5 || window_px > 101 || window_px % 2 == 0) return Status::Error("tracker.window_px must be odd in [5, 101]" + Got(window_px));
  if (pyramid_levels < 0 || pyramid_levels > 8) return Status::Error("tracker.pyramid_levels must be in [0, 8]" + Got(pyramid_levels));
  TD_RETURN_IF_ERROR(InRange("tracker.max_fb_error_px", max_fb_error_px, 0, 100));
  if (!(redetect_fraction > 0 && redetect_fraction <= 1)) return Status::Error("tracker.redetect_fraction must be in (0, 1]" + Got(redetect_fraction));
  if (!(border_px >= 0)) return Status::Error("tracker.border_px must be >= 0" + Got(border_px));
  if (!(derotate_min_deg >= 0 && derotate_min_deg < 45)) return Status::Error("tracker.derotate_min_deg must be in [0, 45) (0 = off)" + Got(derotate_min_deg));
  if (anchor_window_px < 5 || anchor_window_px > 101 || anchor_window_px % 2 == 0) return Status::Error("tracker.anchor_window_px must be odd in [5, 101]" + Got(anchor_window_px));
  if (!(anchor_warp_deg >= 0)) return Status::Error("tracker.anchor_warp_deg must be >= 0" + Got(anchor_warp_deg));
  if (!(anchor_max_shift_px > 0)) return Status::Error("tracker.anchor_max_shift_px must be > 0" + Got(anchor_max_shift_px));
  if (max_templates < 1 || max_templates > 100) return Status::Error("tracker.max_templates must be in [1, 100]" + Got(max_templates));
  if (anchor_max_age < 1) return Status::Error("tracker.anchor_max_age must be >= 1" + Got(anchor_max_age));
  if (!(anchor_max_rotation_deg >= 0 && anchor_max_rotation_deg < 90)) return Status::Error("tracker.anchor_max_rotation_deg must be in [0, 90)" + Got(anchor_max_rotation_deg));
  return Status::Ok();
}

FeatureTracker::FeatureTracker(const TrackerOptions& options, const PinholeCamera& camera) : o_(options), camera_(camera) {}

void FeatureTracker::Reset() {
  prev_pyramid_.clear();
  prev_grey_.release();
  prev_features_.clear();
  anchors_.clear();
  templates_.clear();
  strongest_corner_ = 0;  // the next detection is a full pass again
}

// Frame-to-frame results refined against each track's template (one
// single-level KLT per template frame, started at the frame-to-frame
// position); a track whose template no longer fits is re-anchored here.
void FeatureTracker::RefineAgainstTemplates(const cv::Mat& grey, const std::vector<cv::Mat>& pyramid, std::vector<Observation>* kept) {
  const uint64_t now = frames_ - 1;
  std::map<uint64_t, std::vector<size_t>> by_template;
  for (size_t i = 0; i < kept->size(); ++i) {
    const auto it = anchors_.find((*kept)[i].track_id);
    if (it == anchors_.end() || !templates_.count(it->second.frame) || now - it->second.frame > static_cast<uint64_t>(o_.anchor_max_age)) {
      anchors_[(*kept)[i].track_id] = {now, (*kept)[i].px};
      continue;
    }
    by_template[it->second.frame].push_back(i);
  }
  const cv::Size win(o_.anchor_window_px, o_.anchor_window_px);
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.02);  // starts within a fraction of a pixel
  std::vector<cv::Point2f> src, dst;
  std::vector<uchar> st;
  std::vector<float> err;
  const double W = grey.cols, H = grey.rows;
  for (const auto& [frame, idx] : by_template) {
    src.clear();
    dst.clear();
    for (size_t i : idx) {
      const Anchor& a = anchors_.at((*kept)[i].track_id);
      src.emplace_back(static_cast<float>(a.px.x()), static_cast<float>(a.px.y()));
      dst.emplace_back(static_cast<float>((*kept)[i].px.x()), static_cast<float>((*kept)[i].px.y()));
    }
    // How far the image has turned since the template: the rotation of the
    // group's best-fitting similarity, anchor -> now.
    const Turn turn = FitTurn(src, dst);
    if (turn.deg() > o_.anchor_max_rotation_deg) {
      for (size_t i : idx) anchors_[(*kept)[i].track_id] = {now, (*kept)[i].px};
      continue;
    }
    const Template& tpl = templates_.at(frame);
    if (turn.deg() > o_.anchor_warp_deg) {
      // Turned since: the template is rotated onto this frame by the
      // group's similarity first (a rotated patch biases the fit; a little,
      // once, so small turns go without).
      cv::Mat turned;
      cv::warpAffine(tpl.grey, turned, turn.Affine(), tpl.grey.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      std::vector<cv::Mat> turned_pyramid;
      cv::buildOpticalFlowPyramid(turned, turned_pyramid, win, 0);
      for (auto& p : src) p = turn.Apply(p);
      cv::calcOpticalFlowPyrLK(turned_pyramid, pyramid, src, dst, st, err, win, 0, term, cv::OPTFLOW_USE_INITIAL_FLOW);
    } else {
      cv::calcOpticalFlowPyrLK(tpl.pyramid, pyramid, src, dst, st, err, win, 0, term, cv::OPTFLOW_USE_INITIAL_FLOW);
    }
    for (size_t k = 0; k < idx.size(); ++k) {
      Observation& f = (*kept)[idx[k]];
      const Eigen::Vector2d q(dst[k].x, dst[k].y);
      const bool inside = q.x() >= o_.border_px && q.y() >= o_.border_px && q.x() < W - o_.border_px && q.y() < H - o_.border_px;
      if (st[k] && inside && (q - f.px).norm() <= o_.anchor_max_shift_px) {
        f.px = q;
        f.xy = camera_.Unproject(q).head<2>();
      } else {
        anchors_[f.track_id] = {now, f.px};  // the patch changed: a new template from here
      }
    }
  }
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
  const int want = o_.max_features - static_cast<int>(kept->size());
  if (want <= 0) return;
  auto accept = [&](const cv::Point2f& c) {
    const Eigen::Vector2d p(c.x, c.y);
    int& n = count[static_cast<size_t>(cell_of(p))];
    if (n >= per_cell) return false;
    ++n;
    Observation f;
    f.track_id = next_id_++;
    f.px = p;
    f.xy = camera_.Unproject(p).head<2>();
    kept->push_back(f);
    ++*detected;
    return true;
  };
  std::vector<int> needy;
  for (int k = 0; k < o_.grid_cols * o_.grid_rows; ++k)
    if (count[static_cast<size_t>(k)] < per_cell) needy.push_back(k);
  std::vector<cv::Point2f> corners;
  std::vector<float> quality;
  if (strongest_corner_ <= 0 || 2 * needy.size() > count.size()) {
    // Most of the image wants features (the first frame, a jump): one pass
    // over it all, the strongest corners first, at most `per_cell` per cell.
    cv::goodFeaturesToTrack(grey, corners, std::min(4 * want, 4 * o_.max_features), o_.quality_level, o_.min_distance_px,
                            mask, quality, 5, 3, false, 0.04);
    if (!quality.empty()) strongest_corner_ = *std::max_element(quality.begin(), quality.end());
    for (const cv::Point2f& c : corners) {
      if (static_cast<int>(kept->size()) >= o_.max_features) break;
      accept(c);
    }
    return;
  }
  // Only the cells short of features (in steady flight, the band the motion
  // brings in): the corner response is computed over them alone (plus its
  // 3-pixel support), with the full image's quality threshold (relative to
  // the strongest corner of the last full pass), and each accepted corner
  // masks its neighbourhood for the cells after it.
  const float min_quality = static_cast<float>(o_.quality_level * strongest_corner_);
  cv::Mat cell_mask;
  for (int k : needy) {
    const int cx = k % o_.grid_cols, cy = k / o_.grid_cols;
    const cv::Rect cell(static_cast<int>(std::lround(cx * cw)), static_cast<int>(std::lround(cy * ch)),
                        static_cast<int>(std::lround((cx + 1) * cw)) - static_cast<int>(std::lround(cx * cw)),
                        static_cast<int>(std::lround((cy + 1) * ch)) - static_cast<int>(std::lround(cy * ch)));
    const cv::Rect roi = (cell + cv::Size(6, 6) - cv::Point(3, 3)) & cv::Rect(0, 0, W, H);
    cell_mask = cv::Mat::zeros(roi.size(), CV_8U);
    const cv::Rect inner = (cell & roi) - roi.tl();
    mask(cell & roi).copyTo(cell_mask(inner));
    if (cv::countNonZero(cell_mask) == 0) continue;
    const int need = per_cell - count[static_cast<size_t>(k)];
    cv::goodFeaturesToTrack(grey(roi), corners, 4 * need, o_.quality_level, o_.min_distance_px, cell_mask, quality, 5, 3,
                            false, 0.04);
    for (size_t i = 0; i < corners.size() && count[static_cast<size_t>(k)] < per_cell; ++i) {
      if (quality[i] < min_quality || static_cast<int>(kept->size()) >= o_.max_features) continue;
      const cv::Point2f c = corners[i] + cv::Point2f(static_cast<float>(roi.x), static_cast<float>(roi.y));
      if (cell_of(Eigen::Vector2d(c.x, c.y)) != k || !accept(c)) continue;
      cv::circle(mask, cv::Point(static_cast<int>(std::lround(c.x)), static_cast<int>(std::lround(c.y))),
                 static_cast<int>(o_.min_distance_px), cv::Scalar(0), -1);
    }
  }
}

StatusOr<TrackedFrame> FeatureTracker::Track(const cv::Mat& image, Timestamp t, const Predictor& predict) {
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
  // Padded for the larger of the two windows (the template fit reads level 0).
  const cv::Size pad(std::max(o_.window_px, o_.anchor_window_px), std::max(o_.window_px, o_.anchor_window_px));
  cv::buildOpticalFlowPyramid(grey, pyramid, pad, o_.pyramid_levels);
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
    // In a turn the patches rotate between frames and KLT's translation-only
    // fit is biased (0.68 px after 25 frames at 0.57 deg per frame). Then the
    // previous frame is turned onto this one by the similarity the tracks
    // themselves show, and the tracks are fitted again from there.
    if (o_.derotate_min_deg > 0) {
      std::vector<bool> good(p0.size());
      for (size_t i = 0; i < p0.size(); ++i)
        good[i] = st[i] && st_back[i] && std::hypot(back[i].x - p0[i].x, back[i].y - p0[i].y) <= o_.max_fb_error_px;
      const Turn turn = FitTurn(p0, p1, good);
      if (turn.pairs >= 8 && turn.deg() > o_.derotate_min_deg) {
        cv::Mat turned;
        cv::warpAffine(prev_grey_, turned, turn.Affine(), prev_grey_.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
        std::vector<cv::Mat> turned_pyramid;
        cv::buildOpticalFlowPyramid(turned, turned_pyramid, pad, o_.pyramid_levels);
        std::vector<cv::Point2f> q0(p0.size());
        for (size_t i = 0; i < p0.size(); ++i) {
          q0[i] = turn.Apply(p0[i]);
          if (!st[i]) p1[i] = q0[i];  // lost in the first pass: start from the turned position
        }
        cv::calcOpticalFlowPyrLK(turned_pyramid, pyramid, q0, p1, st, err, win, o_.pyramid_levels, term, cv::OPTFLOW_USE_INITIAL_FLOW);
        back = q0;
        cv::calcOpticalFlowPyrLK(pyramid, turned_pyramid, p1, back, st_back, err, win, o_.pyramid_levels, term, cv::OPTFLOW_USE_INITIAL_FLOW);
        for (size_t i = 0; i < p0.size(); ++i) {  // the forward-backward check below compares with p0
          back[i].x += p0[i].x - q0[i].x;
          back[i].y += p0[i].y - q0[i].y;
        }
      }
    }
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
  // One copy of this frame (the caller may reuse its buffer) serves as the
  // next frame's turned re-fit source and as a template.
  const cv::Mat own = (o_.derotate_min_deg > 0 || o_.anchor_templates) ? grey.clone() : cv::Mat();
  if (o_.anchor_templates) RefineAgainstTemplates(grey, pyramid, &kept);
  if (kept.size() < static_cast<size_t>(o_.redetect_fraction * o_.max_features)) Detect(grey, &kept, &out.detected);
  if (o_.anchor_templates) {
    // New tracks anchor here; templates no live track uses are dropped.
    const uint64_t now = frames_ - 1;
    std::unordered_map<uint64_t, Anchor> live;
    for (const Observation& f : kept) {
      const auto it = anchors_.find(f.track_id);
      live[f.track_id] = it != anchors_.end() ? it->second : Anchor{now, f.px};
    }
    anchors_ = std::move(live);
    // Each template frame costs a KLT call per frame: past max_templates,
    // the smallest groups move to this frame's template (their refined
    // positions: one template-fit error, once).
    std::map<uint64_t, int> group_size;
    for (const auto& [id, a] : anchors_) ++group_size[a.frame];
    group_size.erase(now);
    if (static_cast<int>(group_size.size()) > o_.max_templates - 1) {
      std::vector<std::pair<int, uint64_t>> by_size;
      for (const auto& [frame, n] : group_size) by_size.emplace_back(n, frame);
      std::sort(by_size.begin(), by_size.end());
      std::set<uint64_t> moved;
      for (size_t k = 0; k + (o_.max_templates - 1) < by_size.size(); ++k) moved.insert(by_size[k].second);
      std::unordered_map<uint64_t, Eigen::Vector2d> px;
      for (const Observation& f : kept) px[f.track_id] = f.px;
      for (auto& [id, a] : anchors_)
        if (moved.count(a.frame)) a = {now, px.at(id)};
    }
    bool here = false;
    std::set<uint64_t> used;
    for (const auto& [id, a] : anchors_) {
      used.insert(a.frame);
      here |= a.frame == now;
    }
    for (auto it = templates_.begin(); it != templates_.end();) {
      if (!used.count(it->first)) it = templates_.erase(it);
      else ++it;
    }
    if (here) {  // this frame's grey image and its level-0 gradient, shared with the pyramid
      Template& t = templates_[now];
      t.grey = own;
      t.pyramid.assign(pyramid.begin(), pyramid.begin() + std::min<std::ptrdiff_t>(2, static_cast<std::ptrdiff_t>(pyramid.size())));
    }
  }
  out.features = kept;
  prev_features_ = std::move(kept);
  prev_pyramid_ = std::move(pyramid);
  if (o_.derotate_min_deg > 0) prev_grey_ = own;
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
