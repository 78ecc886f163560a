#pragma once
// Pinhole camera with OpenCV's distortion model (k1 k2 p1 p2 k3). Camera
// frame: x right, y down, z forward (DESIGN §3). Pixel coordinates have
// their origin at the centre of the top-left pixel (OpenCV convention).

#include <optional>

#include <Eigen/Core>

#include "modules/common/status.h"

namespace touchdown {

struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  bool IsZero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
};

class PinholeCamera {
 public:
  PinholeCamera() = default;
  PinholeCamera(int width, int height, const Eigen::Matrix3d& K, const Distortion& distortion = {});
  // Square pixels, principal point at the image centre.
  static PinholeCamera FromHorizontalFov(int width, int height, double hfov_deg,
                                         const Distortion& distortion = {});

  // Size positive, K upper triangular with positive focal lengths, the
  // principal point inside the image, distortion finite and monotone enough
  // to invert over the image.
  Status Validate() const;

  int width() const { return width_; }
  int height() const { return height_; }
  const Eigen::Matrix3d& K() const { return K_; }
  const Distortion& distortion() const { return distortion_; }
  double fx() const { return K_(0, 0); }
  double fy() const { return K_(1, 1); }

  // Undistorted normalised coordinates -> distorted normalised coordinates.
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted) const;
  // Inverse of Distort (fixed-point iteration, as cv::undistortPoints).
  Eigen::Vector2d Undistort(const Eigen::Vector2d& distorted) const;

  // Camera point -> pixel; nullopt behind the camera (z <= 0).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& x_cam) const;
  // Pixel -> ray (x', y', 1) in the camera frame, distortion removed.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel) const;
  // Pixel -> the pixel an ideal (distortion-free) camera with the same K sees.
  Eigen::Vector2d UndistortPixel(const Eigen::Vector2d& pixel) const;
  bool InImage(const Eigen::Vector2d& pixel, double margin_px = 0) const;

 private:
  int width_ = 0;
  int height_ = 0;
  Eigen::Matrix3d K_ = Eigen::Matrix3d::Identity();
  Distortion distortion_;
};

}  // namespace touchdown
