#include "modules/stamping/consistent_chain.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

namespace touchdown::stamping {

Status ChainOptions::Validate() const {
  if (frames < 2 || frames > 500) return Status::Error("window.chain.frames must be in [2, 500]" + Got(frames));
  if (pairs < 1 || pairs > 20) return Status::Error("window.chain.pairs must be in [1, 20]" + Got(pairs));
  TD_RETURN_IF_ERROR(InRange("window.chain.pixel_sigma", pixel_sigma, 0, 100));
  TD_RETURN_IF_ERROR(InRange("window.chain.huber_sigmas", huber_sigmas, 0, 100));
  TD_RETURN_IF_ERROR(InRange("window.chain.follow_s", follow_s, 0, 1e5));
  TD_RETURN_IF_ERROR(InRange("window.chain.step_rotation_deg", step_rotation_deg, 0, 10));
  TD_RETURN_IF_ERROR(InRange("window.chain.min_baseline_m", min_baseline_m, 0, 1000));
  TD_RETURN_IF_ERROR(InRange("window.chain.max_correction_deg", max_correction_deg, 0, 45));
  if (min_tracks < 3 || min_tracks > 100000) return Status::Error("window.chain.min_tracks must be in [3, 100000]" + Got(min_tracks));
  return Status::Ok();
}

ConsistentChain::ConsistentChain(const ChainOptions& options, double fx, const Rigid3d& cam_from_body)
    : o_(options), fx_(fx), cam_from_body_(cam_from_body) {}

void ConsistentChain::Reset() { frames_.clear(); }

ConsistentChain::Output ConsistentChain::Add(const Input& in) {
  Output out;
  out.pose = in.stamp;
  if (frames_.empty()) {
    out.note = "first frame";
  } else if (in.has_increment && in.increment_from == frames_.back().index && in.increment.R.allFinite() && in.increment.t.allFinite()) {
    // The IMU ties consecutive frames far tighter than the tracks' fit can:
    // the chain follows the increment, pulled toward the stamps as below.
    const Frame& prev = frames_.back();
    Eigen::Matrix3d R = prev.pose.R * in.increment.R;
    Eigen::Vector3d c = prev.pose.t + prev.pose.R * in.increment.t;
    const double a = std::clamp((in.t - prev.t) / o_.follow_s, 0.0, 1.0);
    R = R * ExpSO3(a * LogSO3(R.transpose() * in.stamp.R));
    c += a * (in.stamp.t - c);
    out.pose = Rigid3d(R, c);
    out.followed = true;
  } else {
    const Frame& prev = frames_.back();
    // The prediction: the stamps' relative rotation, the velocities' displacement.
    const Eigen::Matrix3d R_pred = prev.pose.R * (prev.stamp.R.transpose() * in.stamp.R);
    const Eigen::Vector3d& t_cb = cam_from_body_.t;
    Eigen::Vector3d c;
    const bool velocities = in.has_disp && in.disp_from == prev.index && in.disp.allFinite();
    if (velocities) {
      c = prev.pose.t + prev.pose.R * t_cb + in.disp - R_pred * t_cb;
    } else {
      c = prev.pose.t + (in.stamp.t - prev.stamp.t);
      out.note = "no GPS/INS displacement";  // the baselines are the stamps': not fitted against
    }
    // The prior: the stamps' increment, per axis; held about the image-plane
    // axis across the motion (camera frame; R <- R ExpSO3(w)).
    const double sr = o_.step_rotation_deg * kRadPerDeg;
    Eigen::Matrix3d prior = Eigen::Matrix3d::Identity() / (sr * sr);
    if (o_.hold_gauge) {
      const Eigen::Vector3d v = R_pred.transpose() * (c - prev.pose.t);
      const double vn = v.head<2>().norm();
      if (vn > 1e-3) {
        const Eigen::Vector3d a = Eigen::Vector3d::UnitZ().cross(Eigen::Vector3d(v.x() / vn, v.y() / vn, 0));
        constexpr double kHold = 1e4;  // information over the step prior's: held
        prior += kHold / (sr * sr) * a * a.transpose();
      }
    }
    // Pairs: each shared track's rays from an earlier chain frame j and this
    // one must be coplanar with the baseline: r = (b x d_j) . d_k = 0.
    struct Pair {
      Eigen::Vector3d n;  // unit (b x d_j), normalised
      Eigen::Vector3d x;  // this frame's ray in its camera, unit
      double inv_sigma;
    };
    std::vector<Pair> pairs;
    const double sa = o_.pixel_sigma / fx_;  // ray noise [rad]
    if (in.obs && velocities) {
      for (int p = 0, back = 1; p < o_.pairs && back <= static_cast<int>(frames_.size()); ++p, back *= 2) {
        const Frame& j = frames_[frames_.size() - back];
        const Eigen::Vector3d b = c - j.pose.t;
        const double bn = b.norm();
        if (bn < o_.min_baseline_m) continue;
        const Eigen::Vector3d b_hat = b / bn;
        for (const auto& [id, xy] : *in.obs) {
          auto it = j.rays.find(id);
          if (it == j.rays.end()) continue;
          const Eigen::Vector3d m = b_hat.cross(it->second);
          const double mn = m.norm();
          if (mn < 0.1) continue;  // a ray along the baseline
          // Both rays' noise, projected on the constraint's normal.
          pairs.push_back({m / mn, Eigen::Vector3d(xy.x(), xy.y(), 1).normalized(), 1 / (sa * std::sqrt(2.0))});
        }
      }
    }
    Eigen::Matrix3d R = R_pred;
    bool ok = static_cast<int>(pairs.size()) >= o_.min_tracks;
    if (!ok && out.note.empty()) out.note = "only " + std::to_string(pairs.size()) + " track pairs";
    for (int it = 0; ok && it < 5; ++it) {
      Eigen::Matrix3d H = prior;
      const Eigen::Vector3d dr = LogSO3(R_pred.transpose() * R);
      Eigen::Vector3d g = prior * dr;
      for (const Pair& p : pairs) {
        const Eigen::Vector3d d = R * p.x;
        const double r = p.n.dot(d) * p.inv_sigma;
        const double w = std::abs(r) <= o_.huber_sigmas ? 1.0 : o_.huber_sigmas / std::abs(r);
        // d(R ExpSO3(w) x)/dw = -R [x]x.
        const Eigen::RowVector3d J = -(p.n.transpose() * R * Skew(p.x)) * p.inv_sigma;
        H += w * J.transpose() * J;
        g += w * J.transpose() * r;
      }
      const Eigen::Vector3d step = H.ldlt().solve(-g);
      if (!step.allFinite()) {
        ok = false;
        out.note = "fit singular";
        break;
      }
      R = R * ExpSO3(step);
      if (step.norm() < 1e-10) break;
    }
    if (ok) {
      const double dr = LogSO3(R_pred.transpose() * R).norm() / kRadPerDeg;
      if (!R.allFinite()) {
        ok = false;
        out.note = "fit diverged";
      } else if (dr > o_.max_correction_deg) {
        ok = false;
        std::ostringstream e;
        e << "fit moved the prediction " << dr << " deg";
        out.note = e.str();
      }
    }
    if (ok) {
      out.fitted = true;
      out.note.clear();
    } else {
      R = R_pred;
    }
    // The pull toward the window's stamps.
    const double a = std::clamp((in.t - prev.t) / o_.follow_s, 0.0, 1.0);
    R = R * ExpSO3(a * LogSO3(R.transpose() * in.stamp.R));
    c += a * (in.stamp.t - c);
    out.pose = Rigid3d(R, c);
  }
  out.followed ? ++followed_ : out.fitted ? ++fitted_ : ++predicted_;

  Frame f;
  f.index = in.index;
  f.t = in.t;
  f.pose = out.pose;
  f.stamp = in.stamp;
  if (in.obs) {
    f.rays.reserve(in.obs->size());
    for (const auto& [id, xy] : *in.obs) f.rays.emplace(id, (out.pose.R * Eigen::Vector3d(xy.x(), xy.y(), 1)).normalized());
  }
  frames_.push_back(std::move(f));
  while (static_cast<int>(frames_.size()) > o_.frames) frames_.pop_front();
  return out;
}

}  // namespace touchdown::stamping
