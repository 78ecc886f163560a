#include "modules/depth/pose_refiner.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "modules/common/stats.h"

namespace touchdown::depth {
namespace {

// The state: rotation (3), translation (3), gain, bias.
using Vector8d = Eigen::Matrix<double, 8, 1>;
using Matrix8d = Eigen::Matrix<double, 8, 8>;

struct Sample {
  float i, gx, gy;
};

// The bilinear interpolant of an image at (x, y), in [0, w-1) x [0, h-1),
// and its exact derivatives (so the Jacobian is the residual's own).
Sample SampleAt(const cv::Mat& img, double x, double y) {
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const float a = static_cast<float>(x - x0), b = static_cast<float>(y - y0);
  const float* r0 = img.ptr<float>(y0) + x0;
  const float* r1 = img.ptr<float>(y0 + 1) + x0;
  const float dx0 = r0[1] - r0[0], dx1 = r1[1] - r1[0];
  const float top = r0[0] + a * dx0, bot = r1[0] + a * dx1;
  return {top + b * (bot - top), dx0 + b * (dx1 - dx0), bot - top};
}

}  // namespace

Status PoseRefiner::Options::Validate() const {
  std::ostringstream e;
  if (levels < 1 || levels > 5) e << "depth.refine.levels must be in [1, 5], got " << levels;
  else if (points < 100 || points > 100000) e << "depth.refine.points must be in [100, 100000], got " << points;
  else if (max_iterations < 1 || max_iterations > 100) e << "depth.refine.max_iterations must be in [1, 100], got " << max_iterations;
  else if (!(prior_rotation_deg > 0 && prior_rotation_deg <= 10))
    e << "depth.refine.prior_rotation_deg must be in (0, 10], got " << prior_rotation_deg;
  else if (!(prior_translation_m > 0 && prior_translation_m <= 100))
    e << "depth.refine.prior_translation_m must be in (0, 100], got " << prior_translation_m;
  else if (!(huber_k > 0 && huber_k <= 100)) e << "depth.refine.huber_k must be in (0, 100], got " << huber_k;
  else if (!(max_correction_sigmas > 0 && max_correction_sigmas <= 1000))
    e << "depth.refine.max_correction_sigmas must be in (0, 1000], got " << max_correction_sigmas;
  else if (min_points < 10 || min_points > points)
    e << "depth.refine.min_points must be in [10, depth.refine.points], got " << min_points;
  else if (min_frames < 1 || min_frames > 1000) e << "depth.refine.min_frames must be in [1, 1000], got " << min_frames;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

PoseRefiner::PoseRefiner(const Eigen::Matrix3d& K, int width, int height, const Options& options)
    : K_(K), width_(width), height_(height), options_(options) {}

void PoseRefiner::SetReference(const cv::Mat& reference) {
  levels_.clear();
  const Eigen::Matrix3d K_inv = K_.inverse();
  cv::Mat img = reference;
  for (int l = 0; l < options_.levels; ++l) {
    if (l > 0) {
      cv::Mat down;
      cv::pyrDown(img, down);
      img = down;
    }
    if (img.cols < 16 || img.rows < 16) break;
    Level L;
    L.image = img;
    L.scale = std::ldexp(1.0, l);
    // pyrDown centres pixel i of a level on pixel 2i of the one below, so
    // full-resolution p = scale p_l and K_l = diag(1/scale, 1/scale, 1) K.
    L.K = Eigen::Vector3d(1 / L.scale, 1 / L.scale, 1).asDiagonal() * K_;
    // One pixel per square cell, the one of largest gradient, where it is
    // textured at all: spread over the image (a rigid motion is fixed by
    // the whole field, not by the few sharpest edges).
    const int want = std::max(options_.points >> (2 * l), 100);
    const int cell = std::max(2, static_cast<int>(std::lround(std::sqrt(double(img.cols) * img.rows / want))));
    for (int cy = 2; cy + cell <= img.rows - 2; cy += cell)
      for (int cx = 2; cx + cell <= img.cols - 2; cx += cell) {
        float best = 0;
        int bu = -1, bv = -1;
        for (int v = cy; v < cy + cell; ++v) {
          const float *r = img.ptr<float>(v), *up = img.ptr<float>(v - 1), *dn = img.ptr<float>(v + 1);
          for (int u = cx; u < cx + cell; ++u) {
            const float gx = 0.5f * (r[u + 1] - r[u - 1]), gy = 0.5f * (dn[u] - up[u]);
            const float g2 = gx * gx + gy * gy;
            if (g2 > best) {
              best = g2;
              bu = u;
              bv = v;
            }
          }
        }
        constexpr float kMinGradient = 1.0f;  // grey levels per pixel
        if (bu < 0 || best < kMinGradient * kMinGradient) continue;
        Point p;
        p.u0 = L.scale * bu;
        p.v0 = L.scale * bv;
        p.X = K_inv * Eigen::Vector3d(p.u0, p.v0, 1.0);
        p.intensity = img.at<float>(bv, bu);
        const int gu = std::clamp(static_cast<int>(std::lround(p.u0)), 0, width_ - 1);
        const int gv = std::clamp(static_cast<int>(std::lround(p.v0)), 0, height_ - 1);
        p.gamma_index = gv * width_ + gu;
        L.points.push_back(p);
      }
    levels_.push_back(std::move(L));
  }
}

PoseRefiner::Result PoseRefiner::Refine(const cv::Mat& frame, const RelativeMotion& stamp, const cv::Mat& gamma,
                                        const ReferencePlane& plane, const Falloff& falloff) const {
  Result res;
  res.motion = stamp;
  if (levels_.empty()) {
    res.fallback = "no reference";
    return res;
  }
  // The frame's pyramid.
  std::vector<cv::Mat> fl(levels_.size());
  for (size_t l = 0; l < levels_.size(); ++l) {
    if (l == 0) fl[l] = frame;
    else cv::pyrDown(fl[l - 1], fl[l]);
  }
  const float* gam = gamma.ptr<float>(0);
  const double inv_d = 1.0 / plane.d;

  // The prior: the stamp, per axis (rotation rad, translation m), except
  // the image shift along the baseline (rotation about the image-plane axis
  // across it, translation along it), which one frame's images cannot tell
  // from an offset of the reference's gamma: it is held at the stamp
  // (information 1e4 times the rest; Options::hold_along_baseline).
  const double sr = options_.prior_rotation_deg * kRadPerDeg, st = options_.prior_translation_m;
  Vector8d prior_diag = Vector8d::Zero();
  prior_diag.head<3>().setConstant(1 / (sr * sr));
  prior_diag.segment<3>(3).setConstant(1 / (st * st));
  Matrix8d prior_info = prior_diag.asDiagonal();
  if (options_.hold_along_baseline) {
    const double tn = stamp.T.head<2>().norm();
    if (tn > 1e-6) {
      const Eigen::Vector3d t_hat(stamp.T.x() / tn, stamp.T.y() / tn, 0);
      const Eigen::Vector3d a_hat = Eigen::Vector3d::UnitZ().cross(t_hat);
      constexpr double kHold = 1e4;
      prior_info.block<3, 3>(0, 0) += kHold / (sr * sr) * a_hat * a_hat.transpose();
      prior_info.block<3, 3>(3, 3) += kHold / (st * st) * t_hat * t_hat.transpose();
    }
  }
  Eigen::Matrix3d R = stamp.R;
  Eigen::Vector3d T = stamp.T;
  double a = 1, b = 0;
  // The state's distance from the prior means (photometry has none).
  auto deviation = [&](const Eigen::Matrix3d& Rc, const Eigen::Vector3d& Tc) {
    Vector8d c = Vector8d::Zero();
    c << LogSO3(Rc * stamp.R.transpose()), Tc - stamp.T, 0, 0;
    return c;
  };

  // Residuals (and, when J is wanted, their Jacobians) of one level's points.
  struct Row {
    double r;
    Vector8d J;
  };
  std::vector<Row> rows;
  auto residuals = [&](size_t l, const Eigen::Matrix3d& Rc, const Eigen::Vector3d& Tc, double ac, double bc,
                       bool want_j) {
    rows.clear();
    const Level& L = levels_[l];
    const cv::Mat& F = fl[l];
    const double wmax = F.cols - 1.001, hmax = F.rows - 1.001;
    const Eigen::Matrix3d& Kl = L.K;
    for (const Point& p : L.points) {
      const double s = (static_cast<double>(gam[p.gamma_index]) - plane.N.dot(p.X)) * inv_d;
      const Eigen::Vector3d RX = Rc * p.X;
      const Eigen::Vector3d Y = RX + s * Tc;
      const Eigen::Vector3d q = Kl * Y;
      if (!(q.z() > 1e-9)) continue;
      const double iz = 1 / q.z(), wx = q.x() * iz, wy = q.y() * iz;
      if (!(wx >= 0 && wy >= 0 && wx < wmax && wy < hmax)) continue;
      const Sample S = SampleAt(F, wx, wy);
      const double c = falloff.At(p.u0, p.v0) / falloff.At(L.scale * wx, L.scale * wy);
      Row row;
      row.r = ac * c * S.i + bc - p.intensity;
      if (want_j) {
        // dw/dY = dw/dq K_l; dY/d(omega) = -[RX]x, dY/dT = s I.
        Eigen::Matrix<double, 2, 3> dw_dq;
        dw_dq << iz, 0, -wx * iz, 0, iz, -wy * iz;
        const Eigen::RowVector3d gY = (Eigen::RowVector2d(S.gx, S.gy) * dw_dq) * Kl * (ac * c);
        row.J.head<3>() = (-gY * Skew(RX)).transpose();
        row.J.segment<3>(3) = s * gY.transpose();
        row.J(6) = c * S.i;
        row.J(7) = 1;
      }
      rows.push_back(row);
    }
  };
  auto robust_sigma = [&]() {
    std::vector<double> abs_r(rows.size());
    for (size_t k = 0; k < rows.size(); ++k) abs_r[k] = std::abs(rows[k].r);
    return std::max(1.4826 * Median(std::move(abs_r)), 0.05);
  };
  // Robust cost over sigma^2 plus the priors', with Huber threshold k sigma.
  auto cost = [&](double sigma, const Vector8d& dev) {
    const double k = options_.huber_k * sigma;
    double c = 0;
    for (const Row& row : rows) {
      const double ar = std::abs(row.r);
      c += ar <= k ? row.r * row.r : 2 * k * ar - k * k;
    }
    return c / (sigma * sigma) + dev.dot(prior_info * dev);
  };

  // A photometric start (gain and bias by least squares at the coarsest
  // level), then the stamp's own alignment at full resolution.
  residuals(levels_.size() - 1, R, T, 1, 0, true);
  if (rows.size() >= 16) {
    // r = c I - I_r at a = 1, b = 0, so I_r = c I - r: fit I_r = a (c I) + b.
    Eigen::Matrix2d H = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (const Row& row : rows) {
      const Eigen::Vector2d j(row.J(6), 1.0);
      H += j * j.transpose();
      rhs += j * (row.J(6) - row.r);
    }
    const Eigen::Vector2d ab = H.ldlt().solve(rhs);
    if (ab.allFinite() && ab.x() > 0.2 && ab.x() < 5) {
      a = ab.x();
      b = ab.y();
    }
  }
  residuals(0, R, T, a, b, false);
  if (static_cast<int>(rows.size()) < options_.min_points) {
    res.fallback = "only " + std::to_string(rows.size()) + " reference pixels inside the frame";
    return res;
  }
  res.sigma_before = robust_sigma();

  for (int l = static_cast<int>(levels_.size()) - 1; l >= 0; --l) {
    residuals(l, R, T, a, b, true);
    if (rows.size() < 16) continue;
    const double sigma = robust_sigma();
    double c_now = cost(sigma, deviation(R, T));
    // Levenberg-Marquardt: a step that does not lower the cost is retried
    // with more damping (a Huber-weighted Gauss-Newton step can overshoot),
    // and the level ends only when none of a few does.
    double lambda = 0;
    for (int it = 0; it < options_.max_iterations; ++it) {
      const double k = options_.huber_k * sigma;
      Matrix8d H = Matrix8d::Zero();
      Vector8d g = Vector8d::Zero();
      for (const Row& row : rows) {
        const double ar = std::abs(row.r), w = ar <= k ? 1.0 : k / ar;
        H.selfadjointView<Eigen::Lower>().rankUpdate(row.J, w);
        g += (w * row.r) * row.J;
      }
      H = H.selfadjointView<Eigen::Lower>();
      H /= sigma * sigma;
      g /= sigma * sigma;
      H += prior_info;
      g += prior_info * deviation(R, T);
      bool accepted = false;
      Vector8d step = Vector8d::Zero();
      for (int attempt = 0; attempt < 5 && !accepted; ++attempt) {
        Matrix8d Hd = H;
        Hd.diagonal() *= 1 + lambda;
        step = Hd.ldlt().solve(-g);
        if (!step.allFinite()) break;
        const Eigen::Matrix3d R_new = ExpSO3(step.head<3>()) * R;
        const Eigen::Vector3d T_new = T + step.segment<3>(3);
        const double a_new = a + step(6), b_new = b + step(7);
        ++res.iterations;
        residuals(l, R_new, T_new, a_new, b_new, true);
        const double c_new =
            rows.size() >= 16 ? cost(sigma, deviation(R_new, T_new)) : std::numeric_limits<double>::infinity();
        if (c_new <= c_now) {
          R = R_new;
          T = T_new;
          a = a_new;
          b = b_new;
          c_now = c_new;
          lambda *= 0.1;
          accepted = true;
        } else {
          lambda = lambda == 0 ? 1e-3 : lambda * 10;
        }
      }
      if (!accepted) {  // keep the last state and go finer
        residuals(l, R, T, a, b, true);
        break;
      }
      if (step.head<3>().norm() < 1e-8 && step.segment<3>(3).norm() < 1e-6) break;
    }
  }

  residuals(0, R, T, a, b, false);
  res.points = static_cast<int>(rows.size());
  const Vector8d dev = deviation(R, T);
  res.rotation_deg = dev.head<3>().norm() / kRadPerDeg;
  res.translation_m = dev.segment<3>(3).norm();
  res.mahalanobis = std::sqrt(dev.head<6>().dot(prior_diag.head<6>().cwiseProduct(dev.head<6>())));
  res.gain = a;
  res.bias = b;
  if (!R.allFinite() || !T.allFinite() || !std::isfinite(a) || !std::isfinite(b)) {
    res.fallback = "refinement diverged (not finite)";
    return res;
  }
  if (res.points < options_.min_points) {
    res.fallback = "only " + std::to_string(res.points) + " reference pixels inside the frame after refinement";
    return res;
  }
  res.sigma_after = robust_sigma();
  if (!(res.sigma_after <= res.sigma_before * 1.001)) {
    std::ostringstream e;
    e << "residual sigma rose from " << res.sigma_before << " to " << res.sigma_after << " grey";
    res.fallback = e.str();
    return res;
  }
  if (!(res.mahalanobis <= options_.max_correction_sigmas)) {
    std::ostringstream e;
    e << "correction " << res.rotation_deg << " deg, " << res.translation_m << " m is " << res.mahalanobis
      << " sigmas from the stamp";
    res.fallback = e.str();
    return res;
  }
  res.motion.R = R;
  res.motion.T = T;
  res.refined = true;
  return res;
}

}  // namespace touchdown::depth
