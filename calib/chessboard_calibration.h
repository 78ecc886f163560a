#pragma once
// Chessboard-based calibration: camera intrinsics (OpenCV) and the
// camera-to-GPS/INS rotation from views of a board (seed §6.4.2).

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "calib/rotation_calibration.h"
#include "modules/common/camera.h"
#include "modules/common/status.h"

namespace touchdown::calib {

struct BoardSpec {
  int cols = 9, rows = 6;  // inner corners, as OpenCV's pattern size
  double square_m = 0.1;
  Status Validate() const;
};
// "CxR" (e.g. "9x6") plus the square size.
StatusOr<BoardSpec> ParseBoard(const std::string& cxr, double square_m);

// Inner corners in pixels (sub-pixel refined), row-major from the first
// corner OpenCV reports; nullopt when the whole board is not found.
std::optional<std::vector<Eigen::Vector2d>> DetectBoard(const cv::Mat& image, const BoardSpec& board);

struct IntrinsicsResult {
  PinholeCamera camera;
  double rms_px = 0;
  int images_used = 0;
  std::vector<std::string> images_without_board;
};
// K and OpenCV distortion (k1 k2 p1 p2 k3) from images of the board.
// Errors: unreadable images (named), fewer than 3 images with a board.
StatusOr<IntrinsicsResult> CalibrateIntrinsics(const std::vector<std::string>& image_paths, const BoardSpec& board);

struct BoardView {
  double t_s = 0;
  std::vector<Eigen::Vector2d> corners_px;  // empty when the board was not found
};

struct CameraGpsInsOptions {
  double max_dt_s = 0.02;     // |t_camera - t_gpsins| for a measurement pair
  int min_common_corners = 10;
  int max_view_pairs = 2000;  // random pairs of pairs, seeded
  uint64_t seed = 1;
  RotationCalibrationOptions rotation;
  Status Validate() const;
};

// Seed §6.4.2. Returns R = unit_from_cam (so cam_from_body = R^T).
// Errors: too few time-matched views, no view pair with enough common corners,
// degenerate motion.
StatusOr<RotationCalibration> CalibrateCameraToGpsIns(const std::vector<BoardView>& views, const PinholeCamera& camera,
                                                      const std::vector<AttitudeSample>& attitudes,
                                                      const CameraGpsInsOptions& options);

// Boeing-style chain (seed §6.4): vehicle unit <- camera-platform unit <- camera.
inline Eigen::Matrix3d Compose(const Eigen::Matrix3d& vehicle_from_platform, const Eigen::Matrix3d& platform_from_cam) {
  return vehicle_from_platform * platform_from_cam;
}

}  // namespace touchdown::calib
