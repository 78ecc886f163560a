#include "modules/common/camera.h"

#include <cmath>
#include <sstream>

namespace touchdown {

PinholeCamera::PinholeCamera(int width, int height, const Eigen::Matrix3d& K,
                             const Distortion& distortion)
    : width_(width), height_(height), K_(K), distortion_(distortion) {}

PinholeCamera PinholeCamera::FromHorizontalFov(int width, int height, double hfov_deg,
                                               const Distortion& distortion) {
  const double f = 0.5 * width / std::tan(0.5 * hfov_deg * M_PI / 180.0);
  Eigen::Matrix3d K;
  K << f, 0, 0.5 * (width - 1), 0, f, 0.5 * (height - 1), 0, 0, 1;
  return PinholeCamera(width, height, K, distortion);
}

Status PinholeCamera::Validate() const {
  std::ostringstream err;
  if (width_ <= 0 || height_ <= 0) {
    err << "image size must be positive, got " << width_ << "x" << height_;
  } else if (!K_.allFinite()) {
    err << "K has non-finite entries";
  } else if (!(K_(0, 0) > 0) || !(K_(1, 1) > 0)) {
    err << "K focal lengths must be positive, got fx=" << K_(0, 0) << " fy=" << K_(1, 1);
  } else if (K_(1, 0) != 0 || K_(2, 0) != 0 || K_(2, 1) != 0 || K_(2, 2) != 1) {
    err << "K must be upper triangular with K[2][2] = 1";
  } else if (K_(0, 2) < 0 || K_(0, 2) > width_ || K_(1, 2) < 0 || K_(1, 2) > height_) {
    err << "principal point (" << K_(0, 2) << ", " << K_(1, 2) << ") is outside the "
        << width_ << "x" << height_ << " image";
  } else {
    const double d[] = {distortion_.k1, distortion_.k2, distortion_.p1, distortion_.p2,
                        distortion_.k3};
    for (double v : d) {
      if (!std::isfinite(v)) {
        err << "distortion coefficients must be finite";
        break;
      }
    }
    if (err.str().empty()) {
      // The corners must round-trip through Undistort/Distort: otherwise the
      // model folds over inside the image and cannot be inverted.
      const Eigen::Vector2d corners[] = {{0, 0}, {width_ - 1.0, 0}, {0, height_ - 1.0},
                                         {width_ - 1.0, height_ - 1.0}};
      for (const auto& c : corners) {
        const Eigen::Vector3d ray = Unproject(c);
        const auto back = Project(ray);
        if (!back || (*back - c).norm() > 0.05) {
          err << "distortion cannot be inverted at pixel (" << c.x() << ", " << c.y() << ")";
          break;
        }
      }
    }
  }
  return err.str().empty() ? Status::Ok() : Status::Error("camera: " + err.str());
}

Eigen::Vector2d PinholeCamera::Distort(const Eigen::Vector2d& u) const {
  const auto& d = distortion_;
  const double x = u.x(), y = u.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  return {x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x),
          y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y};
}

Eigen::Vector2d PinholeCamera::Undistort(const Eigen::Vector2d& dist) const {
  if (distortion_.IsZero()) return dist;
  const auto& d = distortion_;
  Eigen::Vector2d u = dist;
  for (int it = 0; it < 20; ++it) {
    const double x = u.x(), y = u.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    const double dx = 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
    const double dy = d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
    const Eigen::Vector2d next((dist.x() - dx) / radial, (dist.y() - dy) / radial);
    const bool converged = (next - u).squaredNorm() < 1e-24;
    u = next;
    if (converged) break;
  }
  return u;
}

std::optional<Eigen::Vector2d> PinholeCamera::Project(const Eigen::Vector3d& x) const {
  if (!(x.z() > 0)) return std::nullopt;
  const Eigen::Vector2d d = Distort(Eigen::Vector2d(x.x() / x.z(), x.y() / x.z()));
  return Eigen::Vector2d(K_(0, 0) * d.x() + K_(0, 1) * d.y() + K_(0, 2),
                         K_(1, 1) * d.y() + K_(1, 2));
}

Eigen::Vector3d PinholeCamera::Unproject(const Eigen::Vector2d& p) const {
  const double yd = (p.y() - K_(1, 2)) / K_(1, 1);
  const double xd = (p.x() - K_(0, 2) - K_(0, 1) * yd) / K_(0, 0);
  const Eigen::Vector2d u = Undistort(Eigen::Vector2d(xd, yd));
  return {u.x(), u.y(), 1.0};
}

Eigen::Vector2d PinholeCamera::UndistortPixel(const Eigen::Vector2d& p) const {
  const Eigen::Vector3d r = Unproject(p);
  return {K_(0, 0) * r.x() + K_(0, 1) * r.y() + K_(0, 2), K_(1, 1) * r.y() + K_(1, 2)};
}

bool PinholeCamera::InImage(const Eigen::Vector2d& p, double margin) const {
  return p.x() >= -0.5 + margin && p.y() >= -0.5 + margin && p.x() <= width_ - 0.5 - margin &&
         p.y() <= height_ - 0.5 - margin;
}

}  // namespace touchdown
