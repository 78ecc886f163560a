#pragma once
// Feature tracker (DESIGN §6): Shi-Tomasi corners tracked frame to frame by
// pyramidal Lucas-Kanade, with an optional predicted position per track
// (from the motion stamp) as the search start, a forward-backward check,
// refinement against each track's template so errors do not accumulate,
// and re-detection in the emptiest cells of a grid so N features stay
// spread over the image. Every observation carries its track id, pixel
// position and undistorted normalised coordinates (x', y', 1 ray).

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"
#include "modules/common/status.h"
#include "modules/common/time.h"

namespace touchdown::tracking {

struct TrackerOptions {
  int max_features = 300;
  int grid_cols = 8, grid_rows = 6;  // re-detection keeps every cell populated
  double min_distance_px = 10;
  double quality_level = 0.001;      // Shi-Tomasi, relative to the strongest corner
  int window_px = 15;
  int pyramid_levels = 3;
  double max_fb_error_px = 0.5;      // forward-backward check
  double redetect_fraction = 0.8;    // re-detect when fewer than this x max_features survive
  double border_px = 8;
  // Turns: when the tracks show the image turned by more than this between
  // frames, the previous frame is rotated onto the new one and the tracks
  // fitted again (translation-only KLT on rotated patches is biased); 0 = off.
  double derotate_min_deg = 0.25;
  // Drift-free tracks: each frame-to-frame KLT result is refined against the
  // track's template, the patch where it was first seen (or last
  // re-anchored), so sub-pixel errors do not accumulate along a track. A
  // refinement further than anchor_max_shift_px from the frame-to-frame
  // result (the patch changed: turns, relief) or a template older than
  // anchor_max_age frames re-anchors the track at its current position. A
  // template the image has turned from by more than anchor_warp_deg is
  // rotated onto the frame first; beyond anchor_max_rotation_deg the track
  // re-anchors.
  bool anchor_templates = true;
  int anchor_window_px = 21;        // the template fit's window (the precise one; window_px only has to find the track)
  double anchor_max_shift_px = 1.0;
  double anchor_warp_deg = 2.0;
  double anchor_max_rotation_deg = 30.0;
  int anchor_max_age = 200;
  int max_templates = 4;            // template frames kept (the smallest groups re-anchor beyond)
  Status Validate() const;
};

struct Observation {
  uint64_t track_id = 0;
  Eigen::Vector2d px = Eigen::Vector2d::Zero();
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // undistorted normalised coordinates
  int age = 0;                                   // frames tracked before this one (0 = new)
};

struct TrackedFrame {
  uint64_t frame_index = 0;
  Timestamp timestamp;
  std::vector<Observation> features;
  int tracked = 0, lost = 0, detected = 0;
};

class FeatureTracker {
 public:
  // A track's id and previous pixel -> where the motion stamp expects it now.
  using Predictor = std::function<std::optional<Eigen::Vector2d>(uint64_t, const Eigen::Vector2d&)>;

  FeatureTracker(const TrackerOptions& options, const PinholeCamera& camera);

  // Next frame (mono 8/16-bit, the camera's size). `predict`, when given,
  // maps a track's previous pixel position to where the motion stamp
  // expects it now (the search starts there).
  StatusOr<TrackedFrame> Track(const cv::Mat& image, Timestamp t, const Predictor& predict = {});

  // Resets all tracks (e.g. after a camera stall).
  void Reset();

 private:
  void Detect(const cv::Mat& grey, std::vector<Observation>* kept, int* detected);
  void RefineAgainstTemplates(const cv::Mat& grey, const std::vector<cv::Mat>& pyramid, std::vector<Observation>* kept);

  struct Anchor {
    uint64_t frame = 0;  // tracker frame number of the template
    Eigen::Vector2d px = Eigen::Vector2d::Zero();
  };
  TrackerOptions o_;
  PinholeCamera camera_;
  std::unordered_map<uint64_t, Anchor> anchors_;          // track id -> its template
  struct Template {
    cv::Mat grey;
    std::vector<cv::Mat> pyramid;  // level 0 with its gradient
  };
  std::map<uint64_t, Template> templates_;  // frame number -> image, while a track anchors there
  std::vector<cv::Mat> prev_pyramid_;
  cv::Mat prev_grey_;  // for the turned re-fit
  std::vector<Observation> prev_features_;
  uint64_t next_id_ = 1, frames_ = 0;
  double strongest_corner_ = 0;  // min-eigenvalue response of the last full detection's strongest corner
};

// Feature repository: every track's observations by frame, for stamping.
class FeatureRepository {
 public:
  struct Track {
    std::vector<std::pair<uint64_t, Observation>> observations;  // (frame index, observation), in frame order
  };
  void Add(const TrackedFrame& f);
  // Tracks seen in frame `frame_index` or later only are kept; older ones are dropped.
  void DropBefore(uint64_t frame_index);
  const std::unordered_map<uint64_t, Track>& tracks() const { return tracks_; }
  size_t size() const { return tracks_.size(); }

 private:
  std::unordered_map<uint64_t, Track> tracks_;
};

}  // namespace touchdown::tracking
