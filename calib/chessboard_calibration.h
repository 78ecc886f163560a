#pragma once
// Chessboard-based calibration: camera intrinsics (OpenCV) and the
// camera-to-GPS/INS rotation from views of a board (seed §6.4.2).

#include <limits>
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
  // pnp (default): each view's board pose by PnP (IPPE, then Levenberg-
  // Marquardt on the corners' reprojection), seeded by the closed-form
  // hand-eye of seed eq. 6.7 on those poses, then one joint solve (Ceres) of
  // cam_from_body and the board's world orientation, robust on the attitude
  // residuals; it holds when the camera translates, as in every real session.
  // homography: the seed's §6.4.2 method, exact only for a camera rotating
  // about its centre (or a distant board); warned against when the views translate.
  std::string method = "pnp";
  BoardSpec board;            // the board's corner grid and square (PnP; the translation check)
  double max_dt_s = 0.02;     // |t_camera - t_gpsins| for a measurement pair
  int min_common_corners = 10;
  int max_view_pairs = 2000;  // random pairs of pairs, seeded
  uint64_t seed = 1;
  double max_translation_ratio = 0.05;  // views whose baselines exceed this share of the board distance: the homography method is unsafe
  double max_reprojection_px = 2.0;     // pnp: a view whose board pose fits its corners worse is rejected
  double attitude_sigma_deg = 0.1;      // pnp: the GPS/INS attitude noise per axis (the residuals scale it up if it is larger)
  RotationCalibrationOptions rotation;
  Status Validate() const;
};

struct CameraGpsInsCalibration {
  // R = unit_from_cam (cam_from_body = R^T). pnp: pairs_used / pairs_rejected
  // count views, residuals_deg are per used view (the joint solve's attitude
  // residuals); homography: view pairs, as seed §6.4.2.
  RotationCalibration rotation;
  // pnp: the joint solve's 1-sigma of unit_from_cam about the unit's x, y, z
  // axes [deg] (covariance scaled by the residuals' variance); NaN otherwise.
  Eigen::Vector3d sigma_deg = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  // Median over view pairs of the camera baseline over the board distance (from the PnP poses).
  double translation_ratio = 0;
  // Warnings and every view left out, each named by its time.
  std::vector<std::string> notes;
};

// Errors: too few time-matched views, too few usable views or view pairs,
// degenerate motion (rotations about one axis only).
StatusOr<CameraGpsInsCalibration> CalibrateCameraToGpsIns(const std::vector<BoardView>& views, const PinholeCamera& camera,
                                                          const std::vector<AttitudeSample>& attitudes,
                                                          const CameraGpsInsOptions& options);

// Boeing-style chain (seed §6.4): vehicle unit <- camera-platform unit <- camera.
inline Eigen::Matrix3d Compose(const Eigen::Matrix3d& vehicle_from_platform, const Eigen::Matrix3d& platform_from_cam) {
  return vehicle_from_platform * platform_from_cam;
}

}  // namespace touchdown::calib
