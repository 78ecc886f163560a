#include "modules/depth/reference_plane.h"

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>
#include <cmath>
#include <random>
#include <sstream>

namespace touchdown::depth {

Status ReferencePlane::Validate(double max_ray_angle_deg) const {
  std::ostringstream e;
  if (!N.allFinite() || !std::isfinite(d)) {
    e << "reference plane is not finite";
  } else if (std::abs(N.norm() - 1) > 1e-6) {
    e << "reference plane normal is not unit length (|N| = " << N.norm() << ")";
  } else if (!(d > 0)) {
    e << "camera is not above the reference plane (d = " << d << ")";
  } else if (std::abs(N.z()) < std::cos(max_ray_angle_deg * M_PI / 180)) {
    e << "reference plane is nearly parallel to the optical axis (angle "
      << std::acos(std::min(1.0, std::abs(N.z()))) * 180 / M_PI << " deg from it)";
  }
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

ReferencePlane PlaneFromHeight(double z_world, const Rigid3d& world_from_ref) {
  // World plane e_z . X - z = 0 with the normal up (toward a camera above it).
  ReferencePlane p;
  p.N = world_from_ref.R.transpose() * Eigen::Vector3d::UnitZ();
  p.d = world_from_ref.t.z() - z_world;
  return p;
}

Status PlaneFitOptions::Validate() const {
  if (!(inlier_threshold_m > 0)) return Status::Error("plane_fit.inlier_threshold_m must be > 0" + Got(inlier_threshold_m));
  if (iterations < 1) return Status::Error("plane_fit.iterations must be >= 1" + Got(iterations));
  if (min_points < 3) return Status::Error("plane_fit.min_points must be >= 3" + Got(min_points));
  return Status::Ok();
}

StatusOr<ReferencePlane> FitPlaneToWorldPoints(const std::vector<Eigen::Vector3d>& pts, const Rigid3d& world_from_ref,
                                               const PlaneFitOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  if (static_cast<int>(pts.size()) < o.min_points) {
    return Status::Error("too few feature points for a reference plane (" + std::to_string(pts.size()) + " < " +
                         std::to_string(o.min_points) + ")");
  }
  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<size_t> pick(0, pts.size() - 1);
  Eigen::Vector3d best_n = Eigen::Vector3d::UnitZ();
  double best_c = 0;
  size_t best_count = 0;
  for (int it = 0; it < o.iterations; ++it) {
    const Eigen::Vector3d& a = pts[pick(rng)];
    const Eigen::Vector3d& b = pts[pick(rng)];
    const Eigen::Vector3d& c = pts[pick(rng)];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-9) continue;
    n.normalize();
    const double off = -n.dot(a);
    size_t count = 0;
    for (const auto& p : pts) count += std::abs(n.dot(p) + off) < o.inlier_threshold_m;
    if (count > best_count) {
      best_count = count;
      best_n = n;
      best_c = off;
    }
  }
  if (best_count < 3) return Status::Error("feature points are degenerate (collinear or coincident)");
  // Least squares on the inliers: normal = smallest eigenvector of the scatter.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  int n = 0;
  for (const auto& p : pts)
    if (std::abs(best_n.dot(p) + best_c) < o.inlier_threshold_m) {
      mean += p;
      ++n;
    }
  mean /= n;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : pts)
    if (std::abs(best_n.dot(p) + best_c) < o.inlier_threshold_m) scatter += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
  if (es.eigenvalues()(1) < 1e-9 * std::max(1.0, es.eigenvalues()(2))) {
    return Status::Error("feature points are degenerate (collinear or coincident)");
  }
  Eigen::Vector3d nw = es.eigenvectors().col(0);
  // Orient toward the camera.
  if (nw.dot(world_from_ref.t - mean) < 0) nw = -nw;
  ReferencePlane p;
  p.N = world_from_ref.R.transpose() * nw;
  p.d = nw.dot(world_from_ref.t - mean);
  TD_RETURN_IF_ERROR(p.Validate());
  return p;
}

}  // namespace touchdown::depth

namespace touchdown::depth {

StatusOr<double> GroundHeightByPlaneSweep(const cv::Mat& reference, const Rigid3d& world_from_ref, const cv::Mat& other,
                                          const Rigid3d& world_from_other, const Eigen::Matrix3d& K, double dmin,
                                          double dmax) {
  if ((world_from_other.t - world_from_ref.t).norm() < 1e-3) return Status::Error("plane sweep needs a baseline");
  cv::Mat r4, o4, rf, of;
  reference.convertTo(rf, CV_32F);
  other.convertTo(of, CV_32F);
  cv::resize(rf, r4, {}, 0.25, 0.25, cv::INTER_AREA);
  cv::resize(of, o4, {}, 0.25, 0.25, cv::INTER_AREA);
  Eigen::Matrix3d K4 = K;
  K4.row(0) *= 0.25;
  K4.row(1) *= 0.25;
  K4(0, 2) = (K(0, 2) + 0.5) * 0.25 - 0.5;
  K4(1, 2) = (K(1, 2) + 0.5) * 0.25 - 0.5;
  const RelativeMotion m = RelativeMotionBetween(world_from_ref, world_from_other);
  const Eigen::Matrix3d K4i = K4.inverse();
  double best_cost = 1e300, best_z = 0;
  const int steps = 400;
  for (int s = 0; s < steps; ++s) {
    const double dist = dmin * std::pow(dmax / dmin, static_cast<double>(s) / (steps - 1));
    const double z = world_from_ref.t.z() - dist;
    const ReferencePlane p = PlaneFromHeight(z, world_from_ref);
    if (!p.Validate().ok()) continue;
    const Eigen::Matrix3d G = K4 * (m.R - m.T * p.N.transpose() / p.d) * K4i;
    double cost = 0;
    int n = 0;
    for (int v = 0; v < r4.rows; v += 2)
      for (int u = 0; u < r4.cols; u += 2) {
        const Eigen::Vector3d q = G * Eigen::Vector3d(u, v, 1);
        if (q.z() <= 0) continue;
        const double x = q.x() / q.z(), y = q.y() / q.z();
        if (x < 0 || y < 0 || x >= o4.cols - 1 || y >= o4.rows - 1) continue;
        const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
        const double a = x - x0, b = y - y0;
        const double val = (1 - b) * ((1 - a) * o4.at<float>(y0, x0) + a * o4.at<float>(y0, x0 + 1)) +
                           b * ((1 - a) * o4.at<float>(y0 + 1, x0) + a * o4.at<float>(y0 + 1, x0 + 1));
        cost += std::abs(val - r4.at<float>(v, u));
        ++n;
      }
    if (n < r4.rows * r4.cols / 40) continue;  // too little overlap to judge
    cost /= n;
    if (cost < best_cost) {
      best_cost = cost;
      best_z = z;
    }
  }
  if (best_cost == 1e300) return Status::Error("plane sweep found no overlapping plane");
  return best_z;
}

}  // namespace touchdown::depth
