#pragma once
// Landing-target detector (seed §2.5, DESIGN §8). The target is a
// checkerboard of N x M squares, so its (N-1) x (M-1) inner corners lie on an
// integer lattice in board coordinates.
//
//  1. Corners: local maxima of the saddle response -det(Hessian) = Ixy^2 -
//     Ixx Iyy, built from separable Gaussian-derivative kernels, on the
//     pyramid level where a square spans 6-12 pixels (one level per octave
//     of the square-size range). X-junctions of any orientation respond;
//     edges (one curvature) and blobs (same-sign curvatures) do not.
//  2. A discrete set H of homographies lattice -> image, each placing the
//     board's inner-corner lattice at a seed corner: without a motion stamp,
//     the affine bases spanned by a seed and two of its neighbours (a full
//     homography after refinement on the inliers); with a stamp, corners are
//     rectified to the ground plane through the camera's attitude and height,
//     the scale is the known square size, and H shrinks to rotations (in
//     `rotation_step_deg`) and offsets.
//  3. Score f(h) = sum_i exp(-d_i^2 / (2 sigma^2)) over the corners inside the
//     board's extent under h (d_i = distance to the nearest lattice point,
//     one corner per lattice point, and only corners whose saddle polarity
//     alternates with the lattice parity as a checkerboard's do), maximised
//     over the board's placement.
//     Branch and bound (seed): corners are added nearest the seed first, each
//     adds at most 1, so a hypothesis stops as soon as its sum plus the corners
//     left cannot reach tau, or cannot beat the best so far.
//  4. Accept if f >= tau; inliers = corners within q of a lattice point;
//     the target is at their median; quality = 1 - exp(-(f - n)^2 / (2 w^2))
//     with n = (N-1)(M-1) (lower = more confident: 0 for a perfect board).

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::detection {

struct TargetSpec {
  int squares_x = 6, squares_y = 6;
  double square_m = 1.0;
  int inner_x() const { return squares_x - 1; }
  int inner_y() const { return squares_y - 1; }
  Status Validate() const;
};

struct DetectorOptions {
  TargetSpec target;
  double min_square_px = 6, max_square_px = 40;  // searched without a stamp; with one, expected size +-35 %
  double sigma = 0.12;             // [lattice units] width of the score kernel
  double tau = 16;                 // accept when f(h) >= tau (at most (N-1)(M-1) = 25 for 6x6)
  double inlier_q = 0.25;          // [lattice units]
  double quality_w = 4;            // quality = 1 - exp(-(f - n)^2 / (2 w^2))
  int max_corners = 250;           // strongest corners kept per pyramid level (bounded time)
  double min_corner_response = 1;  // saddle response floor [(grey levels / px^2)^2 at the level]
  double rotation_step_deg = 1.5;  // stamped search
  bool prune = true;               // false: exhaustive search (same answer, slower; for tests)
  int64_t max_pixels = 50'000'000; // larger images are refused
  Status Validate() const;
};

struct Corner {
  Eigen::Vector2d px = Eigen::Vector2d::Zero();  // full-resolution pixel coordinates
  float response = 0;  // saddle strength -det(H)
  // Ring test (as ChESS): 16 samples on a circle a quarter square across;
  // an X-corner is point-symmetric and alternates dark/light every quarter
  // turn; a T-junction on the board's border is not. sum - difference
  // response, >= 0.
  float ring = 0;
  // Saddle orientation and polarity (Ixy, (Iyy - Ixx) / 2), unit length: an
  // X-corner rotated by t is c (cos 2t, sin 2t), and c changes sign from one
  // inner corner of a checkerboard to the next, so neighbours point opposite.
  Eigen::Vector2f polarity = Eigen::Vector2f::Zero();
  int level = 0;
};

// The motion stamp and ground plane, for rectification.
struct GroundStamp {
  PinholeCamera camera;
  Rigid3d world_from_cam;
  double ground_z_m = 0;  // world height of the ground plane under the target
};

struct Detection {
  bool found = false;
  Eigen::Vector2d px = Eigen::Vector2d::Constant(-1);  // median of the inliers [px]
  double score = 0;                 // f(h) of the best homography (also when not found)
  double quality = 1;               // lower = more confident
  int inliers = 0;
  std::vector<Eigen::Vector2d> inlier_px;
  double square_px = 0;             // apparent square size of the best hypothesis [px]
  int corners = 0;                  // corners examined (all levels)
  int64_t hypotheses = 0, pruned = 0;
  // The best hypothesis, for tests: seed corner index (in the level's corner
  // list), level, and its lattice basis / rotation.
  int best_seed = -1, best_level = -1;
  Eigen::Matrix3d lattice_to_image = Eigen::Matrix3d::Zero();
};

class TargetDetector {
 public:
  explicit TargetDetector(const DetectorOptions& options) : o_(options) {}
  const DetectorOptions& options() const { return o_; }

  // `image`: single-channel 8- or 16-bit. Empty, multi-channel, float or
  // oversized images are errors naming the problem; tiny or featureless
  // images are simply "not found".
  StatusOr<Detection> Detect(const cv::Mat& image, const GroundStamp* stamp = nullptr) const;

  // Corners of one pyramid level (level 0 = full resolution), strongest first.
  StatusOr<std::vector<Corner>> Corners(const cv::Mat& image, int level) const;

 private:
  DetectorOptions o_;
};

// The detection's world position from the reference depth map (CV_32F depth
// along the optical axis, NaN unknown): each inlier corner back-projected at
// its depth, median per axis. nullopt when no inlier has a depth.
std::optional<Eigen::Vector3d> LocateInWorld(const Detection& d, const cv::Mat& depth, const PinholeCamera& camera,
                                             const Rigid3d& world_from_cam);

}  // namespace touchdown::detection
