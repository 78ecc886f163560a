#include "sim/target_paste.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "sim/trajectory.h"

namespace touchdown::sim {

Status TargetViewOptions::Validate() const {
  if (squares_x < 3 || squares_y < 3) return Status::Error("target view: at least 3x3 squares");
  if (!(square_m > 0)) return Status::Error("target view: square_m must be > 0" + Got(square_m));
  if (!(min_square_px >= 2 && max_square_px >= min_square_px)) return Status::Error("target view: bad square size range");
  if (!(max_tilt_deg >= 0 && max_tilt_deg < 60)) return Status::Error("target view: max_tilt_deg must be in [0, 60)" + Got(max_tilt_deg));
  return Status::Ok();
}

std::optional<TargetView> RandomTargetView(const PinholeCamera& camera, const TargetViewOptions& o, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u01(0, 1);
  const Eigen::Matrix3d K = camera.K();
  for (int attempt = 0; attempt < 200; ++attempt) {
    // Log-uniform scale, uniform orientation, tilt about a random horizontal axis.
    const double s_px = o.min_square_px * std::pow(o.max_square_px / o.min_square_px, u01(rng));
    const double yaw = 2 * M_PI * u01(rng);
    const double tilt = o.max_tilt_deg * M_PI / 180 * std::sqrt(u01(rng));
    const double axis = 2 * M_PI * u01(rng);
    const Eigen::Matrix3d R = LookingDown(Eigen::Vector3d::Zero(), yaw, tilt, axis).R;  // world_from_cam rotation
    const Eigen::Vector2d c(o.margin_px + u01(rng) * (camera.width() - 2 * o.margin_px),
                            o.margin_px + u01(rng) * (camera.height() - 2 * o.margin_px));
    const Eigen::Vector3d ray = K.inverse() * c.homogeneous();  // z = 1
    const double z = camera.fx() * o.square_m / s_px;  // depth of the board centre
    const Eigen::Vector3d t = -R * (ray * z);           // camera centre: board centre at depth z on that ray
    if (t.z() <= 0) continue;
    TargetView v;
    v.world_from_cam = Rigid3d(R, t);
    const Eigen::Matrix3d Rcw = R.transpose();
    Eigen::Matrix3d M;
    M.col(0) = Rcw.col(0);
    M.col(1) = Rcw.col(1);
    M.col(2) = -Rcw * t;
    v.image_from_board = K * M;
    auto project = [&](double x, double y) {
      const Eigen::Vector3d p = v.image_from_board * Eigen::Vector3d(x, y, 1);
      return Eigen::Vector2d(p.head<2>() / p.z());
    };
    const double hx = 0.5 * o.squares_x * o.square_m, hy = 0.5 * o.squares_y * o.square_m;
    bool inside = true;
    for (const auto& [x, y] : {std::pair{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}}) {
      const Eigen::Vector3d pc = Rcw * (Eigen::Vector3d(x, y, 0) - t);
      const Eigen::Vector2d p = project(x, y);
      if (pc.z() <= 0 || !camera.InImage(p, o.margin_px)) inside = false;
    }
    if (!inside) continue;
    v.centre_px = project(0, 0);
    v.square_px = s_px;
    for (int j = 1; j < o.squares_y; ++j)
      for (int i = 1; i < o.squares_x; ++i) v.inner_corners_px.push_back(project(-hx + i * o.square_m, -hy + j * o.square_m));
    return v;
  }
  return std::nullopt;
}

void PasteTarget(const TargetView& v, const TargetViewOptions& o, double dark, double light, cv::Mat* image, double occlude) {
  const double hx = 0.5 * o.squares_x * o.square_m, hy = 0.5 * o.squares_y * o.square_m;
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (const auto& [x, y] : {std::pair{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}}) {
    const Eigen::Vector3d p = v.image_from_board * Eigen::Vector3d(x, y, 1);
    x0 = std::min(x0, p.x() / p.z());
    x1 = std::max(x1, p.x() / p.z());
    y0 = std::min(y0, p.y() / p.z());
    y1 = std::max(y1, p.y() / p.z());
  }
  const Eigen::Matrix3d inv = v.image_from_board.inverse();
  const int c0 = std::max(0, static_cast<int>(std::floor(x0)) - 1), c1 = std::min(image->cols - 1, static_cast<int>(std::ceil(x1)) + 1);
  const int r0 = std::max(0, static_cast<int>(std::floor(y0)) - 1), r1 = std::min(image->rows - 1, static_cast<int>(std::ceil(y1)) + 1);
  const double occl_x = hx - 2 * hx * std::clamp(occlude, 0.0, 0.99);  // board x beyond this is covered
  constexpr int kSs = 4;
  for (int r = r0; r <= r1; ++r) {
    uint8_t* row = image->ptr<uint8_t>(r);
    for (int c = c0; c <= c1; ++c) {
      double sum = 0;
      int covered = 0;
      for (int sy = 0; sy < kSs; ++sy)
        for (int sx = 0; sx < kSs; ++sx) {
          const Eigen::Vector3d b = inv * Eigen::Vector3d(c - 0.5 + (sx + 0.5) / kSs, r - 0.5 + (sy + 0.5) / kSs, 1);
          const double x = b.x() / b.z(), y = b.y() / b.z();
          if (std::abs(x) > hx || std::abs(y) > hy || x > occl_x) continue;
          const int i = static_cast<int>(std::floor((x + hx) / o.square_m)), j = static_cast<int>(std::floor((y + hy) / o.square_m));
          sum += ((i + j) % 2 == 0) ? dark : light;
          ++covered;
        }
      if (covered == 0) continue;
      const double bg = row[c];
      const double val = (sum + bg * (kSs * kSs - covered)) / (kSs * kSs);
      row[c] = static_cast<uint8_t>(std::clamp(std::lround(val), 0L, 255L));
    }
  }
}

}  // namespace touchdown::sim
