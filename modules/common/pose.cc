#include "modules/common/pose.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace touchdown {

RelativeMotion RelativeMotionBetween(const Rigid3d& world_from_ref, const Rigid3d& world_from_cam) {
  RelativeMotion m;
  m.R = world_from_cam.R.transpose() * world_from_ref.R;
  m.T = world_from_cam.R.transpose() * (world_from_ref.t - world_from_cam.t);
  return m;
}

Eigen::Matrix3d NedFromBody(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

void RollPitchYawFromNedFromBody(const Eigen::Matrix3d& r, double* roll, double* pitch,
                                 double* yaw) {
  *pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  *roll = std::atan2(r(2, 1), r(2, 2));
  *yaw = std::atan2(r(1, 0), r(0, 0));
}

Eigen::Matrix3d EnuFromNed() {
  Eigen::Matrix3d m;
  m << 0, 1, 0,  //
      1, 0, 0,   //
      0, 0, -1;
  return m;
}

Eigen::Matrix3d PolarFactor(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

}  // namespace touchdown
