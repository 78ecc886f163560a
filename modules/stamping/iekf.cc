#include "modules/stamping/iekf.h"

#include <utility>
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "modules/common/stats.h"

namespace touchdown::stamping {
namespace {

// Offsets of the non-feature blocks from State::base().
// Time stamps within this of the filter time count as simultaneous (rounding of nanosecond stamps).
constexpr double kTimeSlackS = 1e-6;
constexpr int kOm = 0, kT = 3, kW = 6, kV = 9, kOwr = 12, kTwr = 15, kOrel = 18, kTrel = 21, kF = 24;

}  // namespace

Status IekfOptions::Validate() const {
  if (max_features < 3 || max_features > 200) return Status::Error("iekf.max_features must be in [3, 200]" + Got(max_features));
  if (max_subfilters < 0 || max_subfilters > 1000) return Status::Error("iekf.max_subfilters must be in [0, 1000]" + Got(max_subfilters));
  if (iterations < 1 || iterations > 20) return Status::Error("iekf.iterations must be in [1, 20]" + Got(iterations));
  auto pos = [](double v) { return std::isfinite(v) && v > 0; };
  TD_RETURN_IF_ERROR(InRange("iekf.pixel_sigma", pixel_sigma, 0, 100));
  if (!pos(initial_depth_m)) return Status::Error("iekf.initial_depth_m must be > 0" + Got(initial_depth_m));
  if (!pos(initial_inverse_depth_sigma_frac)) return Status::Error("iekf.initial_inverse_depth_sigma_frac must be > 0" + Got(initial_inverse_depth_sigma_frac));
  struct Ranged {
    const char* name;
    double v, max;
  };
  for (const Ranged& k : {Ranged{"initial_velocity_sigma_mps", initial_velocity_sigma_mps, 100},
                          Ranged{"initial_rate_sigma_radps", initial_rate_sigma_radps, 10}, Ranged{"accel_sigma", accel_sigma, 100},
                          Ranged{"angular_accel_sigma", angular_accel_sigma, 100},
                          Ranged{"gps_position_sigma_m", gps_position_sigma_m, 1000},
                          Ranged{"gps_attitude_sigma_rad", gps_attitude_sigma_rad, 1},
                          Ranged{"mount_rotation_sigma_rad", mount_rotation_sigma_rad, 1},
                          Ranged{"mount_translation_sigma_m", mount_translation_sigma_m, 10}}) {
    TD_RETURN_IF_ERROR(InRange(std::string("iekf.") + k.name, k.v, 0, k.max));
  }
  if (!pos(focal_walk_sigma_px)) return Status::Error("iekf.focal_walk_sigma_px must be > 0" + Got(focal_walk_sigma_px));
  if (warmup_innovations < 0) return Status::Error("iekf.warmup_innovations must be >= 0" + Got(warmup_innovations));
  if (!pos(promote_depth_sigma_m)) return Status::Error("iekf.promote_depth_sigma_m must be > 0" + Got(promote_depth_sigma_m));
  if (min_innovations_between_recentering < 0) return Status::Error("iekf.min_innovations_between_recentering must be >= 0" + Got(min_innovations_between_recentering));
  if (!std::isfinite(gate_chi2) || gate_chi2 < 0) return Status::Error("iekf.gate_chi2 must be >= 0" + Got(gate_chi2));
  if (!(reference_walk_sigma_m >= 0 && reference_walk_sigma_m <= 100)) {
    return Status::Error("iekf.reference_walk_sigma_m must be in [0, 100]" + Got(reference_walk_sigma_m));
  }
  if (!(reference_walk_sigma_rad >= 0 && reference_walk_sigma_rad <= 1)) {
    return Status::Error("iekf.reference_walk_sigma_rad must be in [0, 1]" + Got(reference_walk_sigma_rad));
  }
  return Status::Ok();
}

IekfStamper::IekfStamper(const IekfOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                         const LocalFrame& frame)
    : o_(options), camera_(camera), cam_from_body_(cam_from_body), gps_(frame), aspect_(camera.fy() / camera.fx()) {}

IekfStamper::State IekfStamper::Plus(const State& s, const Eigen::VectorXd& d) {
  State r = s;
  for (size_t k = 0; k < r.features.size(); ++k) {
    r.features[k].y0 += d.segment<2>(3 * static_cast<int>(k));
    r.features[k].q += d(3 * static_cast<int>(k) + 2);
  }
  const int b = s.base();
  r.cur_from_ref.R = ExpSO3(d.segment<3>(b + kOm)) * s.cur_from_ref.R;
  r.cur_from_ref.t += d.segment<3>(b + kT);
  r.omega += d.segment<3>(b + kW);
  r.v += d.segment<3>(b + kV);
  r.world_from_ref_body.R = ExpSO3(d.segment<3>(b + kOwr)) * s.world_from_ref_body.R;
  r.world_from_ref_body.t += d.segment<3>(b + kTwr);
  r.body_from_cam.R = ExpSO3(d.segment<3>(b + kOrel)) * s.body_from_cam.R;
  r.body_from_cam.t += d.segment<3>(b + kTrel);
  r.f += d(b + kF);
  return r;
}

Eigen::VectorXd IekfStamper::Minus(const State& a, const State& b) {
  Eigen::VectorXd d(a.dim());
  for (size_t k = 0; k < a.features.size(); ++k) {
    d.segment<2>(3 * static_cast<int>(k)) = a.features[k].y0 - b.features[k].y0;
    d(3 * static_cast<int>(k) + 2) = a.features[k].q - b.features[k].q;
  }
  const int o = a.base();
  d.segment<3>(o + kOm) = LogSO3(a.cur_from_ref.R * b.cur_from_ref.R.transpose());
  d.segment<3>(o + kT) = a.cur_from_ref.t - b.cur_from_ref.t;
  d.segment<3>(o + kW) = a.omega - b.omega;
  d.segment<3>(o + kV) = a.v - b.v;
  d.segment<3>(o + kOwr) = LogSO3(a.world_from_ref_body.R * b.world_from_ref_body.R.transpose());
  d.segment<3>(o + kTwr) = a.world_from_ref_body.t - b.world_from_ref_body.t;
  d.segment<3>(o + kOrel) = LogSO3(a.body_from_cam.R * b.body_from_cam.R.transpose());
  d.segment<3>(o + kTrel) = a.body_from_cam.t - b.body_from_cam.t;
  d(o + kF) = a.f - b.f;
  return d;
}

Rigid3d IekfStamper::BodyPose(const State& s) const {
  // world_from_body(t) = world_from_body(ref) * body_from_cam * cam_ref_from_cam_t * cam_from_body (eqs. 4.18-4.19).
  return s.world_from_ref_body * s.body_from_cam * s.cur_from_ref.Inverse() * s.body_from_cam.Inverse();
}

Eigen::Vector2d IekfStamper::Project(const State& s, const Eigen::Vector3d& x) const {
  return Eigen::Vector2d(s.f * x.x() / x.z(), s.f * aspect_ * x.y() / x.z());
}

std::optional<Rigid3d> IekfStamper::WorldFromCam() const {
  if (!initialised_) return std::nullopt;
  return x_.world_from_ref_body * x_.body_from_cam * x_.cur_from_ref.Inverse();
}

std::vector<Eigen::Vector3d> IekfStamper::Points() const {
  std::vector<Eigen::Vector3d> pts;
  if (!initialised_) return pts;
  const Rigid3d world_from_ref = x_.world_from_ref_body * x_.body_from_cam;
  for (const Feature& f : x_.features) pts.push_back(world_from_ref * (Eigen::Vector3d(f.y0.x(), f.y0.y(), 1) / f.q));
  return pts;
}

std::vector<IekfStamper::FeatureEstimate> IekfStamper::Features() const {
  std::vector<FeatureEstimate> out;
  const std::vector<Eigen::Vector3d> pts = Points();
  for (size_t k = 0; k < pts.size(); ++k) {
    const double q = x_.features[k].q;
    const int i = 3 * static_cast<int>(k) + 2;
    out.push_back({x_.features[k].id, pts[k], 1 / q, std::sqrt(std::max(0.0, P_(i, i))) / (q * q)});
  }
  return out;
}

double IekfStamper::MedianDepth() const {
  // Depth of the main filter's features from the current camera.
  std::vector<double> z;
  for (const Feature& f : x_.features) {
    const Eigen::Vector3d x = x_.cur_from_ref.R * (Eigen::Vector3d(f.y0.x(), f.y0.y(), 1) / f.q) + x_.cur_from_ref.t;
    if (x.z() > 0) z.push_back(x.z());
  }
  return Median(std::move(z), o_.initial_depth_m);
}

Status IekfStamper::AddGpsIns(const GpsInsSample& s) {
  if (Status st = gps_.Add(s); !st.ok()) {
    ++counters_.rejected_gps;
    return st;
  }
  const double t = s.timestamp.seconds();
  if (!initialised_) return Status::Ok();  // the first frame takes the latest sample (4.5.3)
  if (t < t_ - kTimeSlackS) {
    ++counters_.rejected_gps;
    return Status::Error("GPS/INS sample at t = " + std::to_string(t) + " s is older than the filter (" + std::to_string(t_) + " s)");
  }
  Evolve(t - t_);
  t_ = std::max(t_, t);
  // Attitude and position innovation (eqs. 4.18-4.19), iterated.
  const Rigid3d meas = gps_.entries().back().world_from_body;
  const int n = x_.dim(), b = x_.base();
  const int cols[6] = {b + kOm, b + kT, b + kOwr, b + kTwr, b + kOrel, b + kTrel};
  Eigen::Matrix<double, 6, 6> Sn = Eigen::Matrix<double, 6, 6>::Zero();
  Sn.diagonal() << Eigen::Vector3d::Constant(o_.gps_attitude_sigma_rad * o_.gps_attitude_sigma_rad),
      Eigen::Vector3d::Constant(o_.gps_position_sigma_m * o_.gps_position_sigma_m);
  auto residual = [&](const State& st) {
    const Rigid3d p = BodyPose(st);
    Eigen::Matrix<double, 6, 1> r;
    r << LogSO3(meas.R * p.R.transpose()), meas.t - p.t;
    return r;
  };
  const State pred = x_;
  State it = x_;
  Eigen::MatrixXd H(6, n), L, PHt;
  Eigen::Matrix<double, 6, 6> Lam;
  for (int iter = 0; iter < o_.iterations; ++iter) {
    H.setZero();
    const double eps = 1e-6;
    for (int c : cols) {
      for (int j = 0; j < 3; ++j) {
        Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
        d(c + j) = eps;
        const auto rp = residual(Plus(it, d));
        d(c + j) = -eps;
        const auto rm = residual(Plus(it, d));
        H.col(c + j) = -(rp - rm) / (2 * eps);  // d h / d x = -d r / d x
      }
    }
    PHt = P_ * H.transpose();
    Lam = H * PHt + Sn;
    L = PHt * Lam.inverse();
    const Eigen::VectorXd di = Minus(it, pred);
    const Eigen::VectorXd dn = L * (residual(it) + H * di);
    it = Plus(pred, dn);
  }
  const Eigen::MatrixXd SnX = Sn;
  JosephUpdate(H, PHt, L, 0, &SnX);
  x_ = it;
  ++counters_.gps_innovations;
  return Status::Ok();
}

void IekfStamper::JosephUpdate(const Eigen::MatrixXd& H, const Eigen::MatrixXd& PHt, const Eigen::MatrixXd& L, double noise_var,
                               const Eigen::MatrixXd* noise) {
  // Joseph form (I - L H) P (I - L H)^T + L Sn L^T, evaluated as products that
  // keep P positive semi-definite (the subtractive P - L H P does not when
  // precise measurements meet large process noise), in O(m n^2).
  const Eigen::MatrixXd A = P_ - L * PHt.transpose();  // (I - L H) P
  P_ = A - (A * H.transpose()) * L.transpose();
  if (noise) {
    P_ += L * (*noise) * L.transpose();
  } else {
    P_ += noise_var * L * L.transpose();
  }
  P_ = 0.5 * (P_ + P_.transpose());
}

void IekfStamper::Evolve(double dt) {
  if (dt <= 0) return;
  // eqs. 4.8-4.16: Omega <- R(w dt) Omega, T <- R(w dt) T + V dt; the rest constant.
  const int n = x_.dim(), b = x_.base();
  auto f = [dt](const State& s) {
    State r = s;
    const Eigen::Matrix3d Rw = ExpSO3(s.omega * dt);
    r.cur_from_ref.R = Rw * s.cur_from_ref.R;
    r.cur_from_ref.t = Rw * s.cur_from_ref.t + s.v * dt;
    return r;
  };
  // F differs from the identity only in the (Omega, T) rows, w.r.t. Omega, T, omega, V.
  Eigen::Matrix<double, 6, 12> J;
  const State fx = f(x_);
  for (int j = 0; j < 12; ++j) {
    const double eps = 1e-6;
    Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
    d(b + j) = eps;
    const Eigen::VectorXd dp = Minus(f(Plus(x_, d)), fx);
    d(b + j) = -eps;
    const Eigen::VectorXd dm = Minus(f(Plus(x_, d)), fx);
    J.col(j) = (dp - dm).segment<6>(b) / (2 * eps);
  }
  // P <- F P F^T with F = I except rows b..b+5 = J over columns b..b+11.
  const Eigen::MatrixXd rows = J * P_.middleRows(b, 12);  // 6 x n: new rows b..b+5
  P_.middleRows(b, 6) = rows;
  const Eigen::MatrixXd cols = P_.middleCols(b, 12) * J.transpose();  // n x 6
  P_.middleCols(b, 6) = cols;
  // Sigma_w, scaled by dt (4.5.7): Brownian omega and V, optional focal walk.
  P_.block<3, 3>(b + kW, b + kW).diagonal().array() += o_.angular_accel_sigma * o_.angular_accel_sigma * dt;
  P_.block<3, 3>(b + kV, b + kV).diagonal().array() += o_.accel_sigma * o_.accel_sigma * dt;
  if (o_.estimate_focal) P_(b + kF, b + kF) += o_.focal_walk_sigma_px * o_.focal_walk_sigma_px * dt;
  // Beyond the seed: the reference pose's random walk (IekfOptions::reference_walk_sigma_m).
  P_.block<3, 3>(b + kOwr, b + kOwr).diagonal().array() += o_.reference_walk_sigma_rad * o_.reference_walk_sigma_rad * dt;
  P_.block<3, 3>(b + kTwr, b + kTwr).diagonal().array() += o_.reference_walk_sigma_m * o_.reference_walk_sigma_m * dt;

  // eq. 4.34: the subfilters' features are static, Sigma_w is zero on them.
  x_ = fx;
}

Status IekfStamper::EvolveTo(double t) {
  if (!std::isfinite(t)) return Status::Error("iekf: non-finite frame time");
  if (!initialised_) return Status::Ok();
  if (t < t_ - kTimeSlackS) return Status::Error("iekf: frame at t = " + std::to_string(t) + " s is older than the filter (" + std::to_string(t_) + " s)");
  Evolve(t - t_);
  t_ = std::max(t_, t);
  return Status::Ok();
}

std::optional<Eigen::Vector2d> IekfStamper::PredictPixel(uint64_t id) const {
  if (!initialised_) return std::nullopt;
  std::optional<Eigen::Vector3d> x;
  for (const Feature& f : x_.features) {
    if (f.id == id) x = x_.cur_from_ref.R * (Eigen::Vector3d(f.y0.x(), f.y0.y(), 1) / f.q) + x_.cur_from_ref.t;
  }
  if (!x) {
    for (const Subfilter& s : subs_) {
      if (s.id == id) {
        const Eigen::Vector3d xt = Eigen::Vector3d(s.x(0), s.x(1), 1) / s.x(2);
        x = x_.cur_from_ref.R * (s.tau_from_ref.R.transpose() * (xt - s.tau_from_ref.t)) + x_.cur_from_ref.t;
      }
    }
  }
  if (!x || x->z() <= 0) return std::nullopt;
  const Eigen::Vector2d u = Project(x_, *x);
  const Eigen::Vector2d xn(u.x() / camera_.fx(), u.y() / camera_.fy());
  const Eigen::Vector2d d = camera_.Distort(xn);
  const Eigen::Vector3d p = camera_.K() * Eigen::Vector3d(d.x(), d.y(), 1);
  return p.head<2>();
}

void IekfStamper::Initialise(const tracking::TrackedFrame& f) {
  // 4.5.3: y0 from the first measurements, arbitrary depths, Omega = I, T = 0
  // (zero covariance), omega = V = 0 (large), the latest GPS/INS for the
  // vehicle pose, the nominal mount and focal length.
  // The vehicle pose at the frame time: interpolated, or extrapolated from
  // the last two samples (at constant rates) when the frame is newer.
  const double tf = f.timestamp.seconds();
  Rigid3d g = gps_.entries().back().world_from_body;
  if (const auto gi = gps_.WorldFromBodyAt(tf)) {
    g = *gi;
  } else if (gps_.entries().size() >= 2) {
    const auto& e1 = gps_.entries()[gps_.entries().size() - 1];
    const auto& e0 = gps_.entries()[gps_.entries().size() - 2];
    const double a = std::clamp((tf - e1.t) / std::max(1e-6, e1.t - e0.t), 0.0, 5.0);
    g.t = e1.world_from_body.t + a * (e1.world_from_body.t - e0.world_from_body.t);
    g.R = ExpSO3(a * LogSO3(e1.world_from_body.R * e0.world_from_body.R.transpose())) * e1.world_from_body.R;
  }
  x_ = State();
  const double depth = std::max(1.0, o_.initial_depth_m);
  for (const auto& ob : f.features) {
    if (static_cast<int>(x_.features.size()) >= o_.max_features) break;
    x_.features.push_back({ob.track_id, ob.xy, 1 / depth, true});
  }
  x_.world_from_ref_body = g;
  x_.body_from_cam = cam_from_body_.Inverse();
  x_.f = camera_.fx();
  const int n = x_.dim(), b = x_.base();
  P_ = Eigen::MatrixXd::Zero(n, n);
  const double sy = o_.pixel_sigma / camera_.fx();
  for (int k = 0; k < static_cast<int>(x_.features.size()); ++k) {
    P_(3 * k, 3 * k) = P_(3 * k + 1, 3 * k + 1) = sy * sy;
    P_(3 * k + 2, 3 * k + 2) = std::pow(o_.initial_inverse_depth_sigma_frac / depth, 2);
  }
  P_.block<3, 3>(b + kW, b + kW).diagonal().setConstant(o_.initial_rate_sigma_radps * o_.initial_rate_sigma_radps);
  P_.block<3, 3>(b + kV, b + kV).diagonal().setConstant(o_.initial_velocity_sigma_mps * o_.initial_velocity_sigma_mps);
  P_.block<3, 3>(b + kOwr, b + kOwr).diagonal().setConstant(o_.gps_attitude_sigma_rad * o_.gps_attitude_sigma_rad);
  P_.block<3, 3>(b + kTwr, b + kTwr).diagonal().setConstant(o_.gps_position_sigma_m * o_.gps_position_sigma_m);
  P_.block<3, 3>(b + kOrel, b + kOrel).diagonal().setConstant(o_.mount_rotation_sigma_rad * o_.mount_rotation_sigma_rad);
  P_.block<3, 3>(b + kTrel, b + kTrel).diagonal().setConstant(o_.mount_translation_sigma_m * o_.mount_translation_sigma_m);
  // "a portion such as 0.1 of f(0)": read as a sigma of 10 % (a variance of 0.1 f px^2 is 7 px at 554 px).
  P_(b + kF, b + kF) = o_.estimate_focal ? std::pow(0.1 * x_.f, 2) : 0.0;
  if (o_.estimate_focal) {
    // y0 = y / f: the first measurements fix y0 only together with f.
    const double vf = P_(b + kF, b + kF);
    for (int k = 0; k < static_cast<int>(x_.features.size()); ++k) {
      const Eigen::Vector2d dy0_df = -x_.features[static_cast<size_t>(k)].y0 / x_.f;
      P_.block<2, 2>(3 * k, 3 * k) += dy0_df * dy0_df.transpose() * vf;
      for (int j = 0; j < k; ++j) {
        const Eigen::Vector2d dj = -x_.features[static_cast<size_t>(j)].y0 / x_.f;
        P_.block<2, 2>(3 * k, 3 * j) = dy0_df * dj.transpose() * vf;
        P_.block<2, 2>(3 * j, 3 * k) = dj * dy0_df.transpose() * vf;
      }
      P_.block<2, 1>(3 * k, b + kF) = dy0_df * vf;
      P_.block<1, 2>(b + kF, 3 * k) = dy0_df.transpose() * vf;
    }
  }
  t_ = f.timestamp.seconds();
  initialised_ = true;
  innovations_since_recenter_ = 0;
}

void IekfStamper::RemoveFeatures(const std::vector<bool>& keep) {
  std::vector<int> idx;
  State s = x_;
  s.features.clear();
  for (size_t k = 0; k < keep.size(); ++k) {
    if (!keep[k]) continue;
    s.features.push_back(x_.features[k]);
    for (int j = 0; j < 3; ++j) idx.push_back(3 * static_cast<int>(k) + j);
  }
  if (s.features.size() == x_.features.size()) return;
  for (int j = 0; j < 25; ++j) idx.push_back(x_.base() + j);
  const int m = static_cast<int>(idx.size());
  Eigen::MatrixXd P(m, m);
  for (int r = 0; r < m; ++r)
    for (int c = 0; c < m; ++c) P(r, c) = P_(idx[r], idx[c]);
  P_ = std::move(P);
  x_ = std::move(s);
}

bool IekfStamper::FeatureModel(const State& s, int k, Eigen::Vector2d* h, Eigen::Matrix<double, 2, 3>* Hf,
                               Eigen::Matrix<double, 2, 6>* Hp, Eigen::Vector2d* Hfoc) const {
  // eq. 4.17: y = pi(R(Omega) X_ref + T), X_ref = [y0; 1] / q.
  const Feature& f = s.features[static_cast<size_t>(k)];
  const Eigen::Vector3d ray(f.y0.x(), f.y0.y(), 1);
  const Eigen::Vector3d Rp = s.cur_from_ref.R * ray / f.q;
  const Eigen::Vector3d X = Rp + s.cur_from_ref.t;
  if (!(f.q > 0) || X.z() <= 1e-6) return false;
  *h = Project(s, X);
  if (!Hf) return true;
  const double iz = 1 / X.z();
  Eigen::Matrix<double, 2, 3> dpi;
  dpi << s.f * iz, 0, -s.f * X.x() * iz * iz, 0, s.f * aspect_ * iz, -s.f * aspect_ * X.y() * iz * iz;
  Hf->leftCols<2>() = dpi * s.cur_from_ref.R.leftCols<2>() / f.q;
  Hf->col(2) = -dpi * Rp / f.q;
  Hp->leftCols<3>() = -dpi * Skew(Rp);
  Hp->rightCols<3>() = dpi;
  *Hfoc = Eigen::Vector2d(X.x() * iz, aspect_ * X.y() * iz);
  return true;
}

Eigen::Vector2d IekfStamper::Measured(const tracking::Observation& o) const {
  // Undistorted pixel offsets from the principal point, in units of the nominal fx.
  return Eigen::Vector2d(o.xy.x() * camera_.fx(), o.xy.y() * camera_.fx() * aspect_);
}

void IekfStamper::InnovateFeatures(const std::vector<const tracking::Observation*>& obs) {
  // obs[k] measures main feature k (eq. 4.17), or is null (not seen).
  std::vector<int> seen;
  for (int k = 0; k < static_cast<int>(obs.size()); ++k)
    if (obs[k]) seen.push_back(k);
  if (seen.empty()) return;
  const int m = static_cast<int>(seen.size()), n = x_.dim(), b = x_.base();
  const double sn2 = o_.pixel_sigma * o_.pixel_sigma;
  const State pred = x_;
  State it = x_;
  Eigen::MatrixXd H(2 * m, n), H_used, L, PHt, Lam;
  Eigen::VectorXd r(2 * m);
  for (int iter = 0; iter < o_.iterations; ++iter) {
    H.setZero();
    bool valid = true;
    for (int i = 0; i < m && valid; ++i) {
      Eigen::Vector2d h, Hfoc;
      Eigen::Matrix<double, 2, 3> Hf;
      Eigen::Matrix<double, 2, 6> Hp;
      valid = FeatureModel(it, seen[i], &h, &Hf, &Hp, &Hfoc);
      H.block<2, 3>(2 * i, 3 * seen[i]) = Hf;
      H.block<2, 6>(2 * i, b + kOm) = Hp;
      H.block<2, 1>(2 * i, b + kF) = Hfoc;
      r.segment<2>(2 * i) = Measured(*obs[seen[i]]) - h;
    }
    if (!valid) break;  // an iterate put a feature behind the camera: keep the previous one
    PHt = P_ * H.transpose();
    Lam = H * PHt;
    Lam.diagonal().array() += sn2;
    const Eigen::LLT<Eigen::MatrixXd> llt(Lam);
    if (llt.info() != Eigen::Success) break;
    L = llt.solve(PHt.transpose()).transpose();
    H_used = H;
    it = Plus(pred, L * (r + H * Minus(it, pred)));
  }
  if (L.size() == 0) return;
  JosephUpdate(H_used, PHt, L, sn2, nullptr);
  x_ = it;
}

namespace {
// Depth variance from an inverse-depth variance (first order): var(rho) = var(q) / q^4.
double DepthVariance(double q, double var_q) { return var_q / (q * q * q * q); }
}  // namespace

void IekfStamper::UpdateSubfilters(const tracking::TrackedFrame& f) {
  std::unordered_map<uint64_t, const tracking::Observation*> by_id;
  for (const auto& ob : f.features) by_id[ob.track_id] = &ob;
  const double sn2 = o_.pixel_sigma * o_.pixel_sigma;
  // Mean depth variance of the main filter (the promotion rule).
  double mean_var = 0;
  for (int k = 0; k < static_cast<int>(x_.features.size()); ++k) mean_var += DepthVariance(x_.features[k].q, P_(3 * k + 2, 3 * k + 2));
  mean_var = x_.features.empty() ? 0 : mean_var / static_cast<double>(x_.features.size());
  const bool warm = counters_.feature_innovations >= static_cast<uint64_t>(o_.warmup_innovations);
  std::vector<Subfilter> kept, promote;
  for (Subfilter& s : subs_) {
    const auto itb = by_id.find(s.id);
    if (itb == by_id.end()) continue;  // lost: removed
    const Eigen::Vector2d y = Measured(*itb->second);
    // eq. 4.32 with the main filter's current Omega, T: X = M ([y; 1] / q - T_tau) + T, M = R R_tau^T
    // (R, T: cur_from_ref; R_tau, T_tau: tau_from_ref).
    const Eigen::Matrix3d M = x_.cur_from_ref.R * s.tau_from_ref.R.transpose();
    const Eigen::Vector3d pred = s.x;
    Eigen::Vector3d it = s.x;
    Eigen::Matrix<double, 2, 3> H = Eigen::Matrix<double, 2, 3>::Zero();
    Eigen::Matrix<double, 3, 2> L = Eigen::Matrix<double, 3, 2>::Zero();
    bool ok = false;
    for (int iter = 0; iter < o_.iterations; ++iter) {
      const Eigen::Vector3d ray(it(0), it(1), 1);
      const Eigen::Vector3d Mp = M * ray / it(2);
      const Eigen::Vector3d X = Mp - M * s.tau_from_ref.t + x_.cur_from_ref.t;
      if (!(it(2) > 0) || X.z() <= 1e-6) break;
      const double iz = 1 / X.z();
      Eigen::Matrix<double, 2, 3> dpi;
      dpi << x_.f * iz, 0, -x_.f * X.x() * iz * iz, 0, x_.f * aspect_ * iz, -x_.f * aspect_ * X.y() * iz * iz;
      H.leftCols<2>() = dpi * M.leftCols<2>() / it(2);
      H.col(2) = -dpi * Mp / it(2);
      Eigen::Matrix2d Lam = H * s.P * H.transpose();
      Lam.diagonal().array() += sn2;
      L = s.P * H.transpose() * Lam.inverse();
      it = pred + L * (y - Project(x_, X) + H * (it - pred));
      ok = true;
    }
    if (!ok || !(it(2) > 0) || !it.allFinite()) continue;  // behind the camera: dropped
    const Eigen::Matrix3d G = Eigen::Matrix3d::Identity() - L * H;
    s.P = G * s.P * G.transpose() + sn2 * L * L.transpose();
    s.x = it;
    s.last_px = itb->second->px;
    const double var = DepthVariance(s.x(2), s.P(2, 2));
    const bool ready = var <= mean_var || var <= o_.promote_depth_sigma_m * o_.promote_depth_sigma_m;
    (ready && warm ? promote : kept).push_back(s);
  }
  // Promotion into the main filter (eqs. 4.35-4.37), zero cross-covariance.
  for (const Subfilter& s : promote) {
    if (static_cast<int>(x_.features.size()) >= o_.max_features) {
      kept.push_back(s);
      continue;
    }
    auto to_ref = [&](const Eigen::Vector3d& x) {
      const Eigen::Vector3d X = s.tau_from_ref.R.transpose() * (Eigen::Vector3d(x(0), x(1), 1) / x(2) - s.tau_from_ref.t);
      return Eigen::Vector3d(X.x() / X.z(), X.y() / X.z(), 1 / X.z());
    };
    const Eigen::Vector3d r0 = to_ref(s.x);
    if (!(r0(2) > 0) || !r0.allFinite()) continue;
    Eigen::Matrix3d J;
    for (int j = 0; j < 3; ++j) {
      const double eps = j < 2 ? 1e-7 : 1e-6 * s.x(2);
      Eigen::Vector3d a = s.x, c = s.x;
      a(j) += eps;
      c(j) -= eps;
      J.col(j) = (to_ref(a) - to_ref(c)) / (2 * eps);
    }
    // Beyond the seed: the subfilter took Omega(tau), T(tau) as exact, which
    // makes a promoted feature overconfident about the reference; its
    // covariance also carries the pose uncertainty (the main filter's current
    // Omega, T block standing in for the one at tau).
    const int n = x_.dim(), b = x_.base();
    Eigen::Matrix<double, 3, 6> Jp;
    for (int j = 0; j < 6; ++j) {
      const double eps = 1e-6;
      Subfilter a = s, c = s;
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d(j % 3) = eps;
      if (j < 3) {
        a.tau_from_ref.R = ExpSO3(d) * s.tau_from_ref.R;
        c.tau_from_ref.R = ExpSO3(-d) * s.tau_from_ref.R;
      } else {
        a.tau_from_ref.t += d;
        c.tau_from_ref.t -= d;
      }
      auto ref = [](const Subfilter& t) {
        const Eigen::Vector3d X = t.tau_from_ref.R.transpose() * (Eigen::Vector3d(t.x(0), t.x(1), 1) / t.x(2) - t.tau_from_ref.t);
        return Eigen::Vector3d(X.x() / X.z(), X.y() / X.z(), 1 / X.z());
      };
      Jp.col(j) = (ref(a) - ref(c)) / (2 * eps);
    }
    const Eigen::Matrix<double, 6, 6> Ppose = P_.block<6, 6>(b + kOm, b + kOm);
    Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n + 3, n + 3);
    P.topLeftCorner(b, b) = P_.topLeftCorner(b, b);
    P.block(0, b + 3, b, 25) = P_.block(0, b, b, 25);
    P.block(b + 3, 0, 25, b) = P_.block(b, 0, 25, b);
    P.block(b + 3, b + 3, 25, 25) = P_.block(b, b, 25, 25);
    P.block<3, 3>(b, b) = J * s.P * J.transpose() + (o_.promote_with_pose_uncertainty ? Eigen::Matrix3d(Jp * Ppose * Jp.transpose()) : Eigen::Matrix3d::Zero());
    P_ = std::move(P);
    x_.features.push_back({s.id, r0.head<2>(), r0(2), false});
    ++counters_.promoted;
  }
  // New features: subfilters at the current pose (4.5.5).
  std::unordered_map<uint64_t, bool> known;
  for (const Feature& ft : x_.features) known[ft.id] = true;
  for (const Subfilter& s : kept) known[s.id] = true;
  const double q = 1 / MedianDepth();
  const double sy = o_.pixel_sigma / camera_.fx();
  for (const auto& ob : f.features) {
    if (static_cast<int>(kept.size()) >= o_.max_subfilters) break;
    if (known.count(ob.track_id)) continue;
    Subfilter s;
    s.id = ob.track_id;
    s.x << ob.xy, q;
    s.P.diagonal() << sy * sy, sy * sy, std::pow(o_.initial_inverse_depth_sigma_frac * q, 2);
    s.tau_from_ref.R = x_.cur_from_ref.R;
    s.tau_from_ref.t = x_.cur_from_ref.t;
    s.last_px = ob.px;
    kept.push_back(s);
    ++counters_.subfilters_created;
  }
  subs_ = std::move(kept);
}

void IekfStamper::Recenter() {
  // eqs. 4.38-4.43 on the main filter, the covariance through the Jacobian.
  auto g = [this](const State& s) {
    State r = s;
    for (Feature& f : r.features) {
      const Eigen::Vector3d X = s.cur_from_ref.R * (Eigen::Vector3d(f.y0.x(), f.y0.y(), 1) / f.q) + s.cur_from_ref.t;
      f.y0 = X.head<2>() / X.z();
      f.q = 1 / X.z();
    }
    const Rigid3d body = BodyPose(s);
    r.cur_from_ref = Rigid3d();
    r.world_from_ref_body = body;
    return r;
  };
  const int n = x_.dim();
  const State gx = g(x_);
  Eigen::MatrixXd J(n, n);
  for (int j = 0; j < n; ++j) {
    const double eps = (j % 3 == 2 && j < x_.base()) ? 1e-6 * x_.features[static_cast<size_t>(j / 3)].q : 1e-6;
    Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
    d(j) = eps;
    const Eigen::VectorXd dp = Minus(g(Plus(x_, d)), gx);
    d(j) = -eps;
    const Eigen::VectorXd dm = Minus(g(Plus(x_, d)), gx);
    J.col(j) = (dp - dm) / (2 * eps);
  }
  P_ = J * P_ * J.transpose();
  P_ = 0.5 * (P_ + P_.transpose());

  // eqs. 4.44-4.45: the subfilters' stored poses into the new reference.
  for (Subfilter& s : subs_) s.tau_from_ref = s.tau_from_ref * x_.cur_from_ref.Inverse();  // the new reference is the camera now
  x_ = gx;
  for (Feature& f : x_.features) f.of_reference = true;
  ++counters_.recenterings;
  innovations_since_recenter_ = 0;
}

StampResult IekfStamper::AddFrame(const tracking::TrackedFrame& f) {
  StampResult res;
  res.frame_index = f.frame_index;
  res.t_s = f.timestamp.seconds();
  if (!std::isfinite(res.t_s)) {
    res.status = "non-finite frame time";
    return res;
  }
  gps_.DropBefore(res.t_s - kGpsHistoryHorizonS);  // a long flight keeps only what stamping can still use
  if (!initialised_) {
    if (gps_.entries().empty()) {
      res.status = "no GPS/INS yet";
      res.outside_gps = true;
      return res;
    }
    Initialise(f);
    res.ok = true;
    res.world_from_cam = *WorldFromCam();
    res.status = "GPS/INS only (first frame)";
    return res;
  }
  if (Status s = EvolveTo(res.t_s); !s.ok()) {
    res.status = s.message();
    return res;
  }
  // Match the main filter's features to the frame; gate; drop the unseen ones.
  std::unordered_map<uint64_t, const tracking::Observation*> by_id;
  for (const auto& ob : f.features) by_id[ob.track_id] = &ob;
  std::vector<const tracking::Observation*> obs(x_.features.size(), nullptr);
  std::vector<bool> keep(x_.features.size(), false);
  const double sn2 = o_.pixel_sigma * o_.pixel_sigma;
  const int b = x_.base();
  for (size_t k = 0; k < x_.features.size(); ++k) {
    const auto it = by_id.find(x_.features[k].id);
    if (it == by_id.end()) {
      ++counters_.lost;
      continue;
    }
    Eigen::Vector2d h, Hfoc;
    Eigen::Matrix<double, 2, 3> Hf;
    Eigen::Matrix<double, 2, 6> Hp;
    if (!FeatureModel(x_, static_cast<int>(k), &h, &Hf, &Hp, &Hfoc)) {  // behind the camera: dropped
      ++counters_.behind;
      continue;
    }
    if (o_.gate_chi2 > 0) {
      // This feature's predicted innovation covariance: chi-square gate.
      Eigen::Matrix<double, 2, 9> Hk;
      Hk << Hf, Hp;
      const int kk = static_cast<int>(3 * k);
      const int idx[9] = {kk, kk + 1, kk + 2, b + kOm, b + kOm + 1, b + kOm + 2, b + kT, b + kT + 1, b + kT + 2};
      Eigen::Matrix<double, 9, 9> Pk;
      for (int r = 0; r < 9; ++r)
        for (int c = 0; c < 9; ++c) Pk(r, c) = P_(idx[r], idx[c]);
      Eigen::Matrix2d S = Hk * Pk * Hk.transpose();
      S.diagonal().array() += sn2;
      const Eigen::Vector2d r = Measured(*it->second) - h;
      if (r.dot(S.ldlt().solve(r)) > o_.gate_chi2) {
        ++counters_.gated;
        continue;
      }
    }
    obs[k] = it->second;
    keep[k] = true;
  }
  InnovateFeatures(obs);
  RemoveFeatures(keep);
  ++counters_.feature_innovations;
  ++innovations_since_recenter_;
  UpdateSubfilters(f);
  bool any_ref = false;
  for (const Feature& ft : x_.features) any_ref |= ft.of_reference;
  if (!any_ref && innovations_since_recenter_ >= o_.min_innovations_between_recentering) Recenter();
  res.ok = true;
  res.world_from_cam = *WorldFromCam();
  res.status = x_.features.empty() ? "no features in the filter (GPS/INS only)" : "ok";
  if (!res.world_from_cam.IsFinite() || !P_.allFinite()) {
    res.ok = false;
    res.status = "filter diverged: re-initialised at the next frame";
    initialised_ = false;
    subs_.clear();
    ++counters_.reinitialised;
  }
  return res;
}

}  // namespace touchdown::stamping
