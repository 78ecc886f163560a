#pragma once
// The RMFPP reference plane (DESIGN §5), in reference-camera coordinates:
// points on it satisfy N^T X + d = 0, N is unit and points toward the
// camera, d > 0 is the camera's distance from the plane.

#include <vector>

#include <opencv2/core/mat.hpp>

#include <Eigen/Core>

#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::depth {

struct ReferencePlane {
  Eigen::Vector3d N = -Eigen::Vector3d::UnitZ();
  double d = 100;
  // OK when N is unit, d > 0, and the plane is not nearly parallel to the
  // optical axis (the rays must cross it): |N . z| >= cos(max_ray_angle_deg).
  Status Validate(double max_ray_angle_deg = 80) const;
};

// Horizontal world plane z = z_world seen from `world_from_ref`.
ReferencePlane PlaneFromHeight(double z_world, const Rigid3d& world_from_ref);

struct PlaneFitOptions {
  double inlier_threshold_m = 2.0;  // RANSAC inlier distance
  int iterations = 200;
  int min_points = 10;
  uint64_t seed = 1;
  Status Validate() const;
};

// Robust plane through sparse world points (RANSAC, then least squares on
// the inliers), expressed in the reference camera. Errors: too few points,
// degenerate (collinear) points, or a plane the camera is not above.
StatusOr<ReferencePlane> FitPlaneToWorldPoints(const std::vector<Eigen::Vector3d>& points_world,
                                               const Rigid3d& world_from_ref, const PlaneFitOptions& options);

}  // namespace touchdown::depth

namespace touchdown::depth {

// Mean terrain height under the footprint when nothing else knows it: a
// plane sweep of horizontal planes (distances below the reference camera
// log-spaced over [min_distance_m, max_distance_m]) warping `other` into the
// reference at quarter resolution; returns the world z of the best plane.
// Errors: no baseline, or no candidate overlaps.
StatusOr<double> GroundHeightByPlaneSweep(const cv::Mat& reference, const Rigid3d& world_from_ref, const cv::Mat& other,
                                          const Rigid3d& world_from_other, const Eigen::Matrix3d& K,
                                          double min_distance_m = 5, double max_distance_m = 5000);

}  // namespace touchdown::depth
