#include "daemon/pipeline/sim_camera.h"

#include <algorithm>
#include <chrono>
#include <thread>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "sim/gpsins.h"

namespace touchdown {

StatusOr<std::optional<SourceItem>> SimCamera::Next() {
  if (done_.load()) return std::optional<SourceItem>();
  // A stalled camera: the frames due meanwhile never come.
  for (;;) {
    const Timestamp due = start_ + static_cast<double>(k_ + stalled_) / job_.frame_rate_hz;
    if (!clock_->SleepUntil(due) || done_.load()) return std::optional<SourceItem>();
    if (due.seconds() >= stall_until_.load()) break;
    ++stalled_;
  }
  // Paced: the clock stands still from the frame's time until it is
  // rendered and the pipeline has taken the one before.
  const bool paced = behind_ && pace_clock_;
  if (paced) {
    pace_clock_->Hold();
    while (behind_() && !done_.load()) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (done_.load()) {
      pace_clock_->Release();
      return std::optional<SourceItem>();
    }
  }
  const double t = clock_->Now().seconds();
  // The flight model's motion up to the frame time: its thread steps every
  // few milliseconds (on the held clock too), so wait for it briefly.
  const double h_imu = job_.imu.enabled ? 0.5 / job_.imu.rate_hz : 0.0;
  const double t0 = started_ ? std::min(last_t_, next_imu_ - h_imu) : t - h_imu;
  std::vector<sim::FlightComputerSim::Motion> history = fc_.History(t0);
  for (int i = 0; i < 1000 && (history.empty() || history.back().t_s < t) && !done_.load(); ++i) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    history = fc_.History(t0);
  }
  if (history.empty()) {  // the flight computer's thread has not run: its current state
    const auto snap = fc_.snapshot();
    history.push_back({t, snap.enu, snap.velocity, snap.roll_rad, snap.pitch_rad, snap.yaw_rad});
  }
  const Rigid3d world_from_body = MotionAt(history, t).world_from_body;
  SourceItem item;
  item.frame.sequence = k_.fetch_add(1) + stalled_.load();
  // The camera's clock may run off the GPS/INS clock (issue 27; 0 by default).
  const double jitter = job_.gpsins.camera_time_jitter_s > 0 ? job_.gpsins.camera_time_jitter_s * n01_(rng_) : 0.0;
  item.frame.timestamp = Timestamp::FromSeconds(t + job_.gpsins.camera_time_offset_s + jitter);
  const Rigid3d world_from_cam = world_from_body * body_from_cam_;
  item.frame.image = renderer_.Render(world_from_cam, t, job_.world.seed * 100003 + item.frame.sequence).image;
  item.truth_world_from_cam = world_from_cam;
  if (corrupt_.load() > 0) {
    --corrupt_;
    const cv::Mat& good = item.frame.image;
    switch (corrupted_++ % 3) {
      case 0: item.frame.image = cv::Mat::zeros(good.size(), good.type()); break;
      case 1: {
        cv::Mat noise(good.size(), good.type());
        cv::randu(noise, 0, good.depth() == CV_16U ? 65536 : 256);
        item.frame.image = noise;
        break;
      }
      default: item.frame.image = cv::Mat(good.rows / 2, good.cols / 2, good.type(), cv::Scalar(128)); break;
    }
  }
  // GPS/INS at its rate since the last frame, from the true motion at each
  // sample's time (none while a gap withholds it).
  if (started_) {
    const double dt = 1 / job_.gpsins.rate_hz;
    for (double tg = std::max(last_t_ + dt, next_gps_); tg <= t; tg += dt) {
      next_gps_ = tg + dt;
      if (tg < gpsins_gap_until_.load()) continue;
      const Motion m = MotionAt(history, tg);
      item.gps.push_back(Sample(tg, m.world_from_body, m.velocity));
    }
  }
  // The IMU at its rate on the GPS/INS clock, from the first frame on.
  if (job_.imu.enabled) {
    const double dt = 1 / job_.imu.rate_hz;
    if (!started_) next_imu_ = t;
    for (; next_imu_ <= t + 1e-9; next_imu_ += dt) {
      ImuSample s = TrueImuAt(history, next_imu_);
      imu_errors_.Apply(&s);
      item.imu.push_back(s);
    }
    imu_samples_ += item.imu.size();
  }
  started_ = true;
  last_t_ = t;
  if (paced) pace_clock_->Release();
  return std::optional<SourceItem>(std::move(item));
}

SimCamera::Motion SimCamera::MotionAt(const std::vector<sim::FlightComputerSim::Motion>& h, double t) const {
  // The flight model's attitude is NED in its own frame; over a few km the
  // two tangent planes differ by hundredths of a degree (ignored).
  auto pose = [&](const sim::FlightComputerSim::Motion& m) {
    return Rigid3d(EnuFromNed() * NedFromBody(m.roll_rad, m.pitch_rad, m.yaw_rad), frames_.SimToWorld(m.enu));
  };
  auto velocity = [&](const sim::FlightComputerSim::Motion& m) {  // the sim's ENU axes to the world's (rotation only)
    return Eigen::Vector3d(frames_.SimToWorld(m.enu + m.velocity) - frames_.SimToWorld(m.enu));
  };
  auto it = std::upper_bound(h.begin(), h.end(), t, [](double x, const sim::FlightComputerSim::Motion& m) { return x < m.t_s; });
  if (it == h.begin() || it == h.end()) {
    const auto& m = it == h.begin() ? h.front() : h.back();
    return {pose(m), velocity(m)};
  }
  const auto& a = *(it - 1);
  const auto& b = *it;
  const double w = (t - a.t_s) / std::max(1e-12, b.t_s - a.t_s);
  const Rigid3d pa = pose(a), pb = pose(b);
  Motion m;
  m.world_from_body.t = (1 - w) * pa.t + w * pb.t;
  m.world_from_body.R = Eigen::Quaterniond(pa.R).slerp(w, Eigen::Quaterniond(pb.R)).toRotationMatrix();
  m.velocity = (1 - w) * velocity(a) + w * velocity(b);
  return m;
}

ImuSample SimCamera::TrueImuAt(const std::vector<sim::FlightComputerSim::Motion>& h, double t) const {
  // Half a sample period either side (the samples' spans tile the time
  // axis, so their sum is the motion's whole change), held inside the
  // history at its ends.
  const double half = 0.5 / job_.imu.rate_hz;
  const double ta = std::max(t - half, h.front().t_s), tb = std::min(t + half, h.back().t_s);
  ImuSample s;
  s.timestamp = Timestamp::FromSeconds(t);
  const Motion c = MotionAt(h, t);
  Eigen::Vector3d accel_world = Eigen::Vector3d::Zero();
  if (tb - ta > 1e-6) {
    const Motion a = MotionAt(h, ta), b = MotionAt(h, tb);
    const Eigen::AngleAxisd d(a.world_from_body.R.transpose() * b.world_from_body.R);
    s.gyro_radps = d.angle() * d.axis() / (tb - ta);
    accel_world = (b.velocity - a.velocity) / (tb - ta);
  }
  s.accel_mps2 = c.world_from_body.R.transpose() * (accel_world - Eigen::Vector3d(0, 0, -sim::kGravityMps2));
  return s;
}

GpsInsSample SimCamera::Sample(double t, const Rigid3d& wb, const Eigen::Vector3d& velocity) {
  sim::BodyState st;
  st.position = wb.t;
  st.velocity = velocity;
  st.world_from_body = wb;
  RollPitchYawFromNedFromBody(EnuFromNed().transpose() * wb.R, &st.roll, &st.pitch, &st.yaw);
  errors_.Advance(t);
  return sim::NoisyGpsIns(st, t, frames_.world, job_.gpsins, rng_, n01_, &errors_);
}

}  // namespace touchdown
