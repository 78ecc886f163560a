#include "calib/chessboard_calibration.h"

#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

namespace touchdown::calib {

Status BoardSpec::Validate() const {
  if (cols < 2 || rows < 2 || cols > 100 || rows > 100) {
    return Status::Error("--board must have 2..100 inner corners per side, got " + std::to_string(cols) + "x" + std::to_string(rows));
  }
  if (!(square_m > 0 && square_m < 10)) return Status::Error("--square-m must be in (0, 10)");
  return Status::Ok();
}

StatusOr<BoardSpec> ParseBoard(const std::string& cxr, double square_m) {
  BoardSpec b;
  b.square_m = square_m;
  char x = 0;
  std::istringstream ss(cxr);
  if (!(ss >> b.cols >> x >> b.rows) || (x != 'x' && x != 'X') || !ss.eof()) {
    return Status::Error("--board must be CxR (inner corners, e.g. 9x6), got '" + cxr + "'");
  }
  TD_RETURN_IF_ERROR(b.Validate());
  return b;
}

std::optional<std::vector<Eigen::Vector2d>> DetectBoard(const cv::Mat& image, const BoardSpec& board) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (grey.depth() == CV_16U) grey.convertTo(grey, CV_8U, 1.0 / 257);
  if (grey.empty() || grey.type() != CV_8UC1) return std::nullopt;
  std::vector<cv::Point2f> corners;
  const cv::Size pattern(board.cols, board.rows);
  if (!cv::findChessboardCorners(grey, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return std::nullopt;
  }
  cv::cornerSubPix(grey, corners, {5, 5}, {-1, -1}, cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
  std::vector<Eigen::Vector2d> out;
  for (const auto& c : corners) out.emplace_back(c.x, c.y);
  return out;
}

StatusOr<IntrinsicsResult> CalibrateIntrinsics(const std::vector<std::string>& paths, const BoardSpec& board) {
  TD_RETURN_IF_ERROR(board.Validate());
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  std::vector<cv::Point3f> grid;
  for (int j = 0; j < board.rows; ++j)
    for (int i = 0; i < board.cols; ++i) grid.emplace_back(i * board.square_m, j * board.square_m, 0);
  IntrinsicsResult r;
  cv::Size size;
  for (const auto& p : paths) {
    const cv::Mat img = cv::imread(p, cv::IMREAD_UNCHANGED);
    if (img.empty()) return Status::Error(p + ": cannot read image");
    if (size.width == 0) size = img.size();
    if (img.size() != size) return Status::Error(p + ": image size differs from the first image's");
    const auto c = DetectBoard(img, board);
    if (!c) {
      r.images_without_board.push_back(p);
      continue;
    }
    std::vector<cv::Point2f> pts;
    for (const auto& e : *c) pts.emplace_back(static_cast<float>(e.x()), static_cast<float>(e.y()));
    image.push_back(pts);
    object.push_back(grid);
  }
  if (image.size() < 3) {
    return Status::Error("need the board in at least 3 images, found it in " + std::to_string(image.size()) + " of " +
                         std::to_string(paths.size()));
  }
  cv::Mat K, dist;
  std::vector<cv::Mat> rvecs, tvecs;
  r.rms_px = cv::calibrateCamera(object, image, size, K, dist, rvecs, tvecs);
  Eigen::Matrix3d Ke;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) Ke(i, j) = K.at<double>(i, j);
  const double* d = dist.ptr<double>();
  r.camera = PinholeCamera(size.width, size.height, Ke, Distortion{d[0], d[1], d[2], d[3], d[4]});
  r.images_used = static_cast<int>(image.size());
  TD_RETURN_IF_ERROR(r.camera.Validate().WithContext("calibrated camera"));
  return r;
}

Status CameraGpsInsOptions::Validate() const {
  if (!(max_dt_s >= 0)) return Status::Error("--max-dt-s must be >= 0");
  if (min_common_corners < 4) return Status::Error("min_common_corners must be >= 4" + Got(min_common_corners));
  if (max_view_pairs < 1) return Status::Error("max_view_pairs must be >= 1" + Got(max_view_pairs));
  return rotation.Validate();
}

StatusOr<RotationCalibration> CalibrateCameraToGpsIns(const std::vector<BoardView>& views, const PinholeCamera& camera,
                                                      const std::vector<AttitudeSample>& attitudes,
                                                      const CameraGpsInsOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  // Measurement pairs: a view with a board and the nearest attitude within max_dt.
  std::vector<AttitudeSample> view_times;
  std::vector<size_t> view_index;
  for (size_t k = 0; k < views.size(); ++k) {
    if (views[k].corners_px.empty()) continue;
    view_times.push_back({views[k].t_s, Eigen::Matrix3d::Identity()});
    view_index.push_back(k);
  }
  const auto matched = PairByTime(view_times, attitudes, o.max_dt_s);
  if (matched.size() < 2) {
    return Status::Error("too few time-matched views: " + std::to_string(matched.size()) + " view(s) with a board have a GPS/INS sample within " +
                         std::to_string(o.max_dt_s) + " s");
  }
  // Calibrated (undistorted, normalised) corner coordinates per matched view.
  std::vector<std::vector<Eigen::Vector2d>> calibrated(matched.size());
  for (size_t m = 0; m < matched.size(); ++m)
    for (const auto& p : views[view_index[matched[m].first]].corners_px) calibrated[m].push_back(camera.Unproject(p).head<2>());
  // Pairs of pairs (all, or a seeded random subset).
  std::vector<std::pair<size_t, size_t>> candidates;
  for (size_t a = 0; a < matched.size(); ++a)
    for (size_t b = a + 1; b < matched.size(); ++b) candidates.emplace_back(a, b);
  std::mt19937_64 rng(o.seed);
  std::shuffle(candidates.begin(), candidates.end(), rng);
  if (static_cast<int>(candidates.size()) > o.max_view_pairs) candidates.resize(o.max_view_pairs);
  std::vector<RelativeRotationPair> pairs;
  for (const auto& [a, b] : candidates) {
    // Full-board detections share every corner, in the same order.
    const size_t common = std::min(calibrated[a].size(), calibrated[b].size());
    if (static_cast<int>(common) < o.min_common_corners || calibrated[a].size() != calibrated[b].size()) continue;
    auto H = HomographyDlt(calibrated[a], calibrated[b]);
    if (!H.ok()) continue;
    RelativeRotationPair p;
    p.camera_rel = RotationFromHomography(*H);
    const Eigen::Matrix3d& R1 = attitudes[matched[a].second].world_from_unit;
    const Eigen::Matrix3d& R1p = attitudes[matched[b].second].world_from_unit;
    p.unit_rel = R1p.transpose() * R1;
    pairs.push_back(p);
  }
  if (pairs.empty()) {
    return Status::Error("no view pair has " + std::to_string(o.min_common_corners) + " common chessboard corners");
  }
  return CalibrateCameraToUnit(pairs, o.rotation);
}

}  // namespace touchdown::calib
