#pragma once
// Synthetic landing targets for the detector's tests and `touchdown eval
// target`: a random view of an N x M checkerboard (scale, orientation,
// image position, perspective tilt) as a virtual camera over the board's
// plane, and its anti-aliased composite into an image.

#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::sim {

struct TargetViewOptions {
  int squares_x = 6, squares_y = 6;
  double square_m = 1.0;
  double min_square_px = 6, max_square_px = 40;  // apparent size at the board centre
  double max_tilt_deg = 20;                      // camera tilt from the board's normal
  double margin_px = 4;                          // the whole board stays this far inside the image
  Status Validate() const;
};

struct TargetView {
  // Board plane z = 0 of a virtual world, board centre at its origin, x along
  // the squares_x side. The camera that sees it (for a motion stamp).
  Rigid3d world_from_cam;
  Eigen::Matrix3d image_from_board = Eigen::Matrix3d::Identity();  // (x, y, 1) [m] -> pixel (homogeneous)
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  double square_px = 0;
  std::vector<Eigen::Vector2d> inner_corners_px;  // (N-1) x (M-1), row-major
};

// A random view with the board entirely inside the image (nullopt after 200 failed draws).
std::optional<TargetView> RandomTargetView(const PinholeCamera& camera, const TargetViewOptions& options, std::mt19937_64& rng);

// Composites the board (dark and light square grey levels) into an 8-bit
// image with 4x4 supersampling; pixels partly covered blend with the background.
// `occlude` in [0, 1): that fraction of the board (a strip on one side) is
// left as background, as if covered.
void PasteTarget(const TargetView& view, const TargetViewOptions& options, double dark, double light, cv::Mat* image,
                 double occlude = 0);

}  // namespace touchdown::sim
