#include "modules/depth/sgbm_baseline.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace touchdown::depth {

Status SgbmOptions::Validate() const {
  if (block_size < 1 || block_size % 2 == 0 || block_size > 21) return Status::Error("sgbm.block_size must be odd in [1, 21]" + Got(block_size));
  if (!(min_depth_factor > 0 && max_depth_factor > min_depth_factor)) return Status::Error("sgbm depth factors must satisfy 0 < min < max, got " + std::to_string(min_depth_factor) + ", " + std::to_string(max_depth_factor));
  if (max_disparities < 16) return Status::Error("sgbm.max_disparities must be >= 16" + Got(max_disparities));
  return Status::Ok();
}

StatusOr<SgbmDepth> SgbmDepthFromPair(const cv::Mat& ref, const Rigid3d& world_from_ref, const cv::Mat& other,
                                      const Rigid3d& world_from_other, const Eigen::Matrix3d& K, double expected_depth,
                                      const SgbmOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  SgbmDepth out;
  const Eigen::Vector3d b = world_from_other.t - world_from_ref.t;
  out.baseline_m = b.norm();
  if (out.baseline_m < 1e-3) return Status::Error("stereo baseline is zero");
  // Rectifying rotation shared by both cameras: x along the baseline, z
  // close to both optical axes (Fusiello et al.).
  const Eigen::Vector3d x = b / out.baseline_m;
  Eigen::Vector3d z = world_from_ref.R.col(2) + world_from_other.R.col(2);
  z -= z.dot(x) * x;
  if (z.norm() < 1e-6) return Status::Error("stereo baseline is along the optical axis");
  z.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_rect;
  world_from_rect << x, y, z;
  const int side = std::max(ref.cols, ref.rows);
  const Eigen::Matrix3d K_inv = K.inverse();
  Eigen::Matrix3d H1 = K * world_from_rect.transpose() * world_from_ref.R * K_inv;
  Eigen::Matrix3d H2 = K * world_from_rect.transpose() * world_from_other.R * K_inv;
  // Shift both so the reference's centre lands at the rectified image's centre.
  const Eigen::Vector3d c = H1 * Eigen::Vector3d(0.5 * (ref.cols - 1), 0.5 * (ref.rows - 1), 1);
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = 0.5 * (side - 1) - c.x() / c.z();
  shift(1, 2) = 0.5 * (side - 1) - c.y() / c.z();
  H1 = shift * H1;
  H2 = shift * H2;
  cv::Mat h1(3, 3, CV_64F), h2(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      h1.at<double>(r, k) = H1(r, k);
      h2.at<double>(r, k) = H2(r, k);
    }
  cv::Mat r1, r2, ref8 = ref, oth8 = other;
  if (ref.depth() != CV_8U) ref.convertTo(ref8, CV_8U, 1.0 / 257);
  if (other.depth() != CV_8U) other.convertTo(oth8, CV_8U, 1.0 / 257);
  cv::warpPerspective(ref8, r1, h1, {side, side}, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  cv::warpPerspective(oth8, r2, h2, {side, side}, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  const double f = K(0, 0);
  const double d_min = f * out.baseline_m / (o.max_depth_factor * expected_depth);
  const double d_max = f * out.baseline_m / (o.min_depth_factor * expected_depth);
  const int min_disp = static_cast<int>(std::floor(d_min));
  const int num = std::min(o.max_disparities, (static_cast<int>(std::ceil(d_max - min_disp)) + 15) / 16 * 16);
  auto sgbm = cv::StereoSGBM::create(min_disp, std::max(16, num), o.block_size, 8 * o.block_size * o.block_size,
                                     32 * o.block_size * o.block_size, 1, 0, 10, 100, 2, cv::StereoSGBM::MODE_SGBM);
  cv::Mat disp;
  const auto t0 = std::chrono::steady_clock::now();
  sgbm->compute(r1, r2, disp);
  out.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  // Back to the reference pixels: p_rect = H1 p, Z_rect = f B / d, rotate to the reference camera.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  out.depth = cv::Mat(ref.rows, ref.cols, CV_32F, cv::Scalar(nan));
  const Eigen::Matrix3d rect_inv = (shift * K).inverse();
  const Eigen::Matrix3d ref_from_rect = world_from_ref.R.transpose() * world_from_rect;
  const int invalid = (min_disp - 1) * 16;
  for (int v = 0; v < ref.rows; ++v)
    for (int u = 0; u < ref.cols; ++u) {
      const Eigen::Vector3d p = H1 * Eigen::Vector3d(u, v, 1);
      const double px = p.x() / p.z(), py = p.y() / p.z();
      const int iu = static_cast<int>(std::lround(px)), iv = static_cast<int>(std::lround(py));
      if (iu < 0 || iv < 0 || iu >= side || iv >= side) continue;
      const int16_t d16 = disp.at<int16_t>(iv, iu);
      if (d16 <= invalid || d16 <= 0) continue;
      const double zr = f * out.baseline_m / (d16 / 16.0);
      const Eigen::Vector3d X = ref_from_rect * (zr * (rect_inv * Eigen::Vector3d(px, py, 1)));
      if (X.z() > 0) out.depth.at<float>(v, u) = static_cast<float>(X.z());
    }
  return out;
}

}  // namespace touchdown::depth
