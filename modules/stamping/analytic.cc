#include "modules/stamping/analytic.h"

#include <utility>
#include <algorithm>
#include <cmath>

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <opencv2/calib3d.hpp>

#include "modules/stamping/ba_costs.h"

namespace touchdown::stamping {
namespace {

Eigen::Matrix3d ToEigen(const cv::Mat& R) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = R.at<double>(i, j);
  return m;
}

// Relative rotation R_rel (X_cur = R_rel X_past + t) from normalised
// correspondences: essential matrix or homography, whichever has more RANSAC
// inliers (the homography when it explains nearly as many: planar terrain);
// of the homography's decompositions, the one nearest the prediction.
std::optional<Eigen::Matrix3d> RelativeRotation(const std::vector<cv::Point2d>& past, const std::vector<cv::Point2d>& cur,
                                                double thresh, const Eigen::Matrix3d& predicted) {
  if (past.size() < 15) return std::nullopt;
  const cv::Mat I = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat inl_e, inl_h;
  const cv::Mat E = cv::findEssentialMat(past, cur, I, cv::RANSAC, 0.999, thresh, inl_e);
  const cv::Mat H = cv::findHomography(past, cur, cv::RANSAC, thresh, inl_h);
  const int ne = E.empty() || E.rows != 3 ? 0 : cv::countNonZero(inl_e);
  const int nh = H.empty() ? 0 : cv::countNonZero(inl_h);
  if (std::max(ne, nh) < 12) return std::nullopt;
  if (nh >= 0.7 * ne && nh > 0) {  // the epipolar test is 1-D and so more lenient: favour the planar model
    std::vector<cv::Mat> Rs, ts, ns;
    cv::decomposeHomographyMat(H, I, Rs, ts, ns);
    std::optional<Eigen::Matrix3d> best;
    double best_a = 1e9;
    for (const cv::Mat& R : Rs) {
      const Eigen::Matrix3d r = ToEigen(R);
      const double a = RotationAngleDeg(r, predicted);
      if (a < best_a) {
        best_a = a;
        best = r;
      }
    }
    return best;
  }
  cv::Mat R, t;
  cv::recoverPose(E, past, cur, I, R, t, inl_e);
  return ToEigen(R);
}

}  // namespace

Status AnalyticOptions::Validate() const {
  if (past_frames < 1 || past_frames > 50) return Status::Error("analytic.past_frames must be in [1, 50]" + Got(past_frames));
  if (future_frames < 0 || future_frames > 50) return Status::Error("analytic.future_frames must be in [0, 50]" + Got(future_frames));
  if (poly_order < 0 || poly_order > 5) return Status::Error("analytic.poly_order must be in [0, 5]" + Got(poly_order));
  for (const auto& [name, v] : {std::pair<const char*, double>{"sigma1_s", sigma1_s}, {"sigma2_s", sigma2_s}, {"rho", rho},
                                 {"rotation_weight_tau_s", rotation_weight_tau_s}, {"pixel_sigma", pixel_sigma}}) {
    if (!(v > 0 && std::isfinite(v))) return Status::Error(std::string("analytic.") + name + " must be > 0 and finite" + Got(v));
  }
  if (features < 0 || features > 5000) return Status::Error("analytic.features must be in [0, 5000]" + Got(features));
  if (!(max_feature_shift_m > 0)) return Status::Error("analytic.max_feature_shift_m must be > 0" + Got(max_feature_shift_m));
  if (!(gps_rotation_weight > 0)) return Status::Error("analytic.gps_rotation_weight must be > 0" + Got(gps_rotation_weight));
  if (!(feature_rotation_weight >= 0)) return Status::Error("analytic.feature_rotation_weight must be >= 0" + Got(feature_rotation_weight));
  if (!(refine_huber_sigmas > 0 && refine_huber_sigmas < 100)) {
    return Status::Error("analytic.refine_huber_sigmas must be in (0, 100), got " + std::to_string(refine_huber_sigmas));
  }
  if (refine_min_residuals < 1 || refine_min_residuals > 100000) {
    return Status::Error("analytic.refine_min_residuals must be in [1, 100000], got " + std::to_string(refine_min_residuals));
  }
  if (refine_max_iterations < 1 || refine_max_iterations > 1000) {
    return Status::Error("analytic.refine_max_iterations must be in [1, 1000], got " + std::to_string(refine_max_iterations));
  }
  if (!(refine_max_gps_distance_m > 0 && refine_max_gps_distance_m < 1e4)) {
    return Status::Error("analytic.refine_max_gps_distance_m must be in (0, 10000), got " + std::to_string(refine_max_gps_distance_m));
  }
  return Status::Ok();
}

AnalyticStamper::AnalyticStamper(const AnalyticOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                                 const LocalFrame& frame)
    : o_(options), camera_(camera), cam_from_body_(cam_from_body), gps_(frame) {}

std::optional<Rigid3d> AnalyticStamper::GpsCameraPose(double t) const {
  const auto wb = gps_.WorldFromBodyAt(t);
  if (!wb) return std::nullopt;
  return *wb * cam_from_body_.Inverse();
}

Eigen::Matrix3d AnalyticStamper::Orientation(double t, const Rigid3d& gps_pose, const std::map<uint64_t, Eigen::Vector2d>& cur,
                                             int* track_rotations) const {
  Eigen::Matrix3d Q = o_.gps_rotation_weight * gps_pose.R;  // eq. 5.3 (slerp between the bracketing samples)
  const double tau2 = 2 * o_.rotation_weight_tau_s * o_.rotation_weight_tau_s;
  *track_rotations = 0;
  for (const Past& p : past_) {
    std::vector<cv::Point2d> a, b;
    for (const auto& [id, xy] : cur) {
      const auto it = p.obs.find(id);
      if (it == p.obs.end()) continue;
      a.emplace_back(it->second.x(), it->second.y());
      b.emplace_back(xy.x(), xy.y());
    }
    const Eigen::Matrix3d predicted = gps_pose.R.transpose() * p.world_from_cam.R;  // X_cur = R_rel X_past
    const auto rel = RelativeRotation(a, b, 1.0 / camera_.fx(), predicted);
    if (!rel) continue;
    const double dt = t - p.t;
    Q += o_.feature_rotation_weight * std::exp(-dt * dt / tau2) * (p.world_from_cam.R * rel->transpose());
    ++*track_rotations;
  }
  return PolarFactor(Q);
}

AnalyticStamper::Location AnalyticStamper::Locate(const tracking::TrackedFrame& f, double t, const Rigid3d& gps_pose,
                                                  const Eigen::Matrix3d& R) const {
  Location loc;
  const int k = o_.poly_order, nc = k + 1;
  const double lo = t - o_.past_frames * frame_dt_, hi = t + std::max(o_.future_frames, 0) * frame_dt_ + 1e-6;
  const auto samples = gps_.Between(lo, hi);
  const Eigen::Vector3d t_bc = cam_from_body_.Inverse().t;
  // The N longest-tracked current features seen in past stamped frames.
  std::vector<const tracking::Observation*>& feats = loc.features;
  for (const auto& o : f.features) {
    for (const Past& p : past_)
      if (p.obs.count(o.track_id)) {
        feats.push_back(&o);
        break;
      }
  }
  std::sort(feats.begin(), feats.end(), [](const auto* a, const auto* b) { return a->age > b->age || (a->age == b->age && a->track_id < b->track_id); });
  if (static_cast<int>(feats.size()) > o_.features) feats.resize(static_cast<size_t>(o_.features));
  const int nl = static_cast<int>(feats.size()), nu = 3 * nc + nl;
  std::vector<Eigen::VectorXd> rows;
  std::vector<double> rhs;
  const double s1 = 2 * o_.sigma1_s * o_.sigma1_s, s2 = 2 * o_.sigma2_s * o_.sigma2_s;
  for (const auto& e : samples) {  // eq. 5.4
    const double dt = e.t - t;
    const Eigen::Vector3d T = e.world_from_body.t + e.world_from_body.R * t_bc;  // calibrated camera location
    for (int d = 0; d < 3; ++d) {
      Eigen::VectorXd row = Eigen::VectorXd::Zero(nu);
      for (int q = 0; q <= k; ++q) row(d * nc + (k - q)) = std::pow(dt, q);  // [dt^k ... dt 1]
      const double scale = std::exp(-dt * dt / s1) / std::max(row.norm(), 1e-3);
      rows.push_back(row * scale);
      rhs.push_back(T[d] * scale);
    }
  }
  for (int i = 0; i < nl; ++i) {  // eq. 5.5
    const Eigen::Vector3d xi = feats[static_cast<size_t>(i)]->xy.homogeneous();
    for (const Past& p : past_) {
      const auto it = p.obs.find(feats[static_cast<size_t>(i)]->track_id);
      if (it == p.obs.end()) continue;
      const Eigen::Matrix3d X = Skew(it->second.homogeneous()), RjT = p.world_from_cam.R.transpose();
      const Eigen::Matrix3d AT = X * RjT;
      const Eigen::Vector3d Al = X * RjT * R * xi, b = X * RjT * p.world_from_cam.t;
      const double dt = p.t - t, w = o_.rho * (1 - std::exp(-dt * dt / s2));
      for (int rr = 0; rr < 2; ++rr) {  // the three rows are dependent: the first two
        Eigen::VectorXd row = Eigen::VectorXd::Zero(nu);
        for (int d = 0; d < 3; ++d) row(d * nc + k) = AT(rr, d);  // alpha_d0 = T_d
        row(3 * nc + i) = Al(rr);
        const double n = row.norm();
        if (n < 1e-12) continue;
        rows.push_back(row * (w / n));
        rhs.push_back(b(rr) * (w / n));
      }
    }
  }
  loc.world_t_cam = loc.poly_world_t_cam = gps_pose.t;
  Eigen::VectorXd x;
  if (!samples.empty()) {  // the polynomial fit alone (eq. 5.4 rows only): the refinement's location prior
    const int np = 3 * nc;
    Eigen::MatrixXd A(static_cast<Eigen::Index>(3 * samples.size()), np);
    Eigen::VectorXd bb(A.rows());
    for (size_t i = 0; i < 3 * samples.size(); ++i) {
      A.row(static_cast<Eigen::Index>(i)) = rows[i].head(np).transpose();
      bb(static_cast<Eigen::Index>(i)) = rhs[i];
    }
    if (A.rows() >= np) {
      const Eigen::VectorXd xp = A.colPivHouseholderQr().solve(bb);
      if (xp.allFinite()) loc.poly_world_t_cam = Eigen::Vector3d(xp(k), xp(nc + k), xp(2 * nc + k));
    }
    for (const auto& e : samples) loc.gps_weight += std::exp(-(e.t - t) * (e.t - t) / s1);
  }
  if (static_cast<int>(rows.size()) >= nu && !samples.empty()) {
    Eigen::MatrixXd A(static_cast<Eigen::Index>(rows.size()), nu);
    Eigen::VectorXd bb(static_cast<Eigen::Index>(rows.size()));
    for (size_t i = 0; i < rows.size(); ++i) {
      A.row(static_cast<Eigen::Index>(i)) = rows[i].transpose();
      bb(static_cast<Eigen::Index>(i)) = rhs[i];
    }
    x = A.colPivHouseholderQr().solve(bb);
    if (x.allFinite()) loc.world_t_cam = Eigen::Vector3d(x(k), x(nc + k), x(2 * nc + k));
  }
  // Beyond the seed (whose method drifted to 100 m in altitude): the feature
  // rows tie the location to the past stamps, so their errors feed back. A
  // location further than max_feature_shift_m from the polynomial fit alone
  // is that feedback running away (turns, where the tracks carry little
  // translation): the frame takes the polynomial fit, flagged.
  if ((loc.world_t_cam - loc.poly_world_t_cam).norm() > o_.max_feature_shift_m) {
    loc.world_t_cam = loc.poly_world_t_cam;
    x.resize(0);  // nor are its feature depths trusted
    loc.shift_rejected = true;
  }
  loc.depth.assign(static_cast<size_t>(nl), -1);
  if (x.size() == nu)
    for (int i = 0; i < nl; ++i) loc.depth[static_cast<size_t>(i)] = x(3 * nc + i);
  return loc;
}

Rigid3d AnalyticStamper::Refine(const Rigid3d& pose, const Location& loc, const Rigid3d& gps_pose,
                                std::vector<Eigen::Vector3d>* points, const std::vector<bool>& use) const {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::EigenQuaternionManifold quat;
  ceres::HuberLoss huber(o_.refine_huber_sigmas);
  const double inv = camera_.fx() / o_.pixel_sigma;
  const Eigen::Quaterniond q(pose.R);
  double qd[4] = {q.x(), q.y(), q.z(), q.w()}, pd[3] = {pose.t.x(), pose.t.y(), pose.t.z()};
  std::vector<std::array<double, 7>> fixed;  // past poses
  fixed.reserve(past_.size());
  for (const Past& p : past_) {
    const Eigen::Quaterniond pq(p.world_from_cam.R);
    fixed.push_back({pq.x(), pq.y(), pq.z(), pq.w(), p.world_from_cam.t.x(), p.world_from_cam.t.y(), p.world_from_cam.t.z()});
  }
  problem.AddParameterBlock(qd, 4, &quat);
  // Beyond the seed (whose refinement drifted): the polynomial fit's location and the
  // polar-factor orientation as priors on the current pose, so the fixed past poses'
  // errors cannot pull it away.
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PositionPrior, 3, 4, 3>(new PositionPrior{
                               loc.poly_world_t_cam, Eigen::Vector3d::Zero(),
                               std::sqrt(std::max(loc.gps_weight, 1.0)) / o_.gps_position_sigma_m}),
                           nullptr, qd, pd);
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<AttitudePrior, 3, 4>(new AttitudePrior{
                               Eigen::Quaterniond(pose.R).conjugate(), Eigen::Quaterniond::Identity(), 1 / o_.orientation_sigma_rad}),
                           nullptr, qd);
  int residuals = 0;
  for (size_t i = 0; i < loc.features.size(); ++i) {
    if (!use[i]) continue;
    const auto* o = loc.features[i];
    double* X = (*points)[i].data();
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Reprojection, 2, 4, 3, 3>(new Reprojection{o->xy, inv}), &huber, qd, pd, X);
    for (size_t j = 0; j < past_.size(); ++j) {
      const auto it = past_[j].obs.find(o->track_id);
      if (it == past_[j].obs.end()) continue;
      problem.AddParameterBlock(fixed[j].data(), 4, &quat);
      problem.AddParameterBlock(fixed[j].data() + 4, 3);
      problem.SetParameterBlockConstant(fixed[j].data());
      problem.SetParameterBlockConstant(fixed[j].data() + 4);
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Reprojection, 2, 4, 3, 3>(new Reprojection{it->second, inv}), &huber,
                               fixed[j].data(), fixed[j].data() + 4, X);
      ++residuals;
    }
  }
  if (residuals < o_.refine_min_residuals) return pose;
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = o_.refine_max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  const Eigen::Quaterniond qr(qd[3], qd[0], qd[1], qd[2]);
  const Rigid3d refined(qr.normalized().toRotationMatrix(), Eigen::Vector3d(pd[0], pd[1], pd[2]));
  // Keep the refinement unless it ran away from the GPS/INS (a bad feature set).
  if (refined.IsFinite() && (refined.t - gps_pose.t).norm() < o_.refine_max_gps_distance_m) return refined;
  return pose;
}

StampResult AnalyticStamper::AddFrame(const tracking::TrackedFrame& f) {
  StampResult r;
  r.frame_index = f.frame_index;
  r.t_s = f.timestamp.seconds();
  const double t = r.t_s;
  gps_.DropBefore(t - kGpsHistoryHorizonS);  // a long flight keeps only what stamping can still use
  if (!past_.empty() && t > past_.back().t) frame_dt_ = 0.7 * frame_dt_ + 0.3 * (t - past_.back().t);
  const auto gps_world_from_cam = GpsCameraPose(t);
  if (!gps_world_from_cam) {
    r.status = "no GPS/INS";
    r.outside_gps = gps_.entries().empty() || t < gps_.entries().front().t || t > gps_.entries().back().t;
    return r;
  }
  std::map<uint64_t, Eigen::Vector2d> cur;
  for (const auto& o : f.features) cur[o.track_id] = o.xy;

  int track_rotations = 0;
  const Eigen::Matrix3d world_R_cam = Orientation(t, *gps_world_from_cam, cur, &track_rotations);  // 5.2.1
  const Location loc = Locate(f, t, *gps_world_from_cam, world_R_cam);                            // 5.2.2
  Rigid3d world_from_cam(world_R_cam, loc.world_t_cam);
  // The features' points along their rays from the stacked solution.
  const size_t nl = loc.features.size();
  std::vector<Eigen::Vector3d> X(nl, Eigen::Vector3d::Zero());
  std::vector<bool> use(nl, false);
  for (size_t i = 0; i < nl; ++i) {
    const double lambda = loc.depth[i];
    if (!(lambda > 0) || !std::isfinite(lambda)) continue;
    X[i] = world_from_cam * (lambda * loc.features[i]->xy.homogeneous());
    use[i] = true;
  }
  if (o_.refine && nl > 0) world_from_cam = Refine(world_from_cam, loc, *gps_world_from_cam, &X, use);  // 5.2.3
  points_.clear();
  for (size_t i = 0; i < nl; ++i)
    if (use[i]) points_.push_back(X[i]);

  r.ok = world_from_cam.IsFinite();
  r.world_from_cam = world_from_cam;
  r.status = past_.empty() ? "GPS/INS only (first frame)" : (track_rotations == 0 ? "no feature rotations" : "ok");
  if (loc.shift_rejected) r.status = "feature location rejected (polynomial fit)";
  if (!r.ok) return r;
  past_.push_back(Past{f.frame_index, t, world_from_cam, cur});
  while (static_cast<int>(past_.size()) > o_.past_frames) past_.pop_front();
  return r;
}

}  // namespace touchdown::stamping
