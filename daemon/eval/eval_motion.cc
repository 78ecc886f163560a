#include "daemon/eval/eval_motion.h"

#include "daemon/eval/eval_common.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include <glog/logging.h>

#include "daemon/eval/plot.h"
#include "daemon/mission/report.h"
#include "modules/capture/sequence.h"
#include "modules/common/stats.h"
#include "modules/stamping/stamper.h"
#include "modules/tracking/sift_tracks.h"

namespace touchdown {
namespace fs = std::filesystem;

const std::vector<std::string>& MotionMethods() { return stamping::StampingMethods(); }

Status EvalMotionOptions::Validate() const {
  if (methods.empty()) return Status::Error("eval motion: no method");
  for (const auto& m : methods) {
    if (std::find(MotionMethods().begin(), MotionMethods().end(), m) == MotionMethods().end()) {
      return Status::Error("--method must be gpsins|iekf|analytic|window|offline|all, got '" + m + "'");
    }
  }
  TD_RETURN_IF_ERROR(tracker.Validate());
  TD_RETURN_IF_ERROR(analytic.Validate());
  TD_RETURN_IF_ERROR(iekf.Validate());
  return window.Validate();
}

namespace {

using SteadyClock = std::chrono::steady_clock;

struct MethodRun {
  std::string name;
  std::vector<std::optional<Rigid3d>> poses;  // per frame
  std::vector<std::string> status;
  double total_ms = 0;
  int resets = 0;  // window: times it slid off the GPS/INS and was reset; iekf: re-initialisations after divergence
  int chain_fitted = 0, chain_predicted = 0;  // window: the consistent chain's frames
  std::optional<stamping::TimeOffsetEstimate> time_offset;  // window, when estimated
  int chain_followed = 0;                                   // window with an IMU: along the IMU-tied increments
  std::optional<stamping::WindowStamper::ImuCounters> imu;  // window, when the sequence has an IMU
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> imu_bias;  // its last gyro / accelerometer bias estimates
  std::optional<Eigen::Vector3d> attitude_bias;  // its last INS attitude bias estimate
};

constexpr size_t kSpanFrames = 40;  // an RMFPP reference's frames (pipeline.depth.frames_per_reference)

struct Metrics {
  double pos_rmse = NAN, rot_rmse = NAN, alt_max = NAN, rpe_t = NAN, rpe_r = NAN;
  // What RMFPP folds in: each frame's pose relative to a reference up to
  // kSpanFrames back (references every kSpanFrames / 2 frames), RMS.
  double span_rot = NAN, span_pos = NAN;
  int stamped = 0, failed = 0;
};

Metrics Evaluate(const MethodRun& run, const std::vector<StampedPose>& truth, const std::vector<double>& t) {
  Metrics m;
  double se = 0, re = 0, alt = 0;
  for (size_t k = 0; k < run.poses.size(); ++k) {
    if (!run.poses[k]) {
      ++m.failed;
      continue;
    }
    ++m.stamped;
    if (truth.empty()) continue;
    const Rigid3d& e = *run.poses[k];
    const Rigid3d& g = truth[k].world_from_cam;
    se += (e.t - g.t).squaredNorm();
    re += std::pow(RotationAngleDeg(e.R, g.R), 2);
    alt = std::max(alt, std::abs(e.t.z() - g.t.z()));
  }
  if (truth.empty() || m.stamped == 0) return m;
  m.pos_rmse = std::sqrt(se / m.stamped);
  m.rot_rmse = std::sqrt(re / m.stamped);
  m.alt_max = alt;
  // Relative pose error over 10 s: every frame i with its frame j closest to t_i + 10 s.
  // RMS error of the estimate's motion from frame i to frame j against the truth's.
  struct RelativeError {
    double st = 0, sr = 0;
    int n = 0;
    void Add(const Rigid3d& gi, const Rigid3d& gj, const Rigid3d& ei, const Rigid3d& ej) {
      const Rigid3d err = (gi.Inverse() * gj).Inverse() * (ei.Inverse() * ej);
      st += err.t.squaredNorm();
      sr += std::pow(RotationAngleDeg(Eigen::Matrix3d::Identity(), err.R), 2);
      ++n;
    }
    void Write(double* trans, double* rot) const {
      if (!n) return;
      *trans = std::sqrt(st / n);
      *rot = std::sqrt(sr / n);
    }
  };
  RelativeError rpe, span;
  for (size_t i = 0; i < t.size(); ++i) {
    size_t j = i;
    while (j + 1 < t.size() && t[j + 1] - t[i] <= 10.0 + 1e-6) ++j;
    if (t[j] - t[i] < 9.0 || !run.poses[i] || !run.poses[j]) continue;
    rpe.Add(truth[i].world_from_cam, truth[j].world_from_cam, *run.poses[i], *run.poses[j]);
  }
  rpe.Write(&m.rpe_t, &m.rpe_r);
  for (size_t r = 0; r + 2 <= t.size(); r += kSpanFrames / 2) {
    if (!run.poses[r]) continue;
    for (size_t k = r + 1; k < std::min(t.size(), r + kSpanFrames); ++k) {
      if (run.poses[k]) span.Add(truth[r].world_from_cam, truth[k].world_from_cam, *run.poses[r], *run.poses[k]);
    }
  }
  span.Write(&m.span_pos, &m.span_rot);
  return m;
}

}  // namespace

Status RunEvalMotion(const EvalMotionOptions& o, const std::function<void(int, int)>& progress) {
  TD_RETURN_IF_ERROR(o.Validate());
  // The targets are per frame on one core (the other runs depth): OpenCV's
  // own worker threads would hide tracking time from the clock.
  struct OneCore {
    int before = cv::getNumThreads();
    OneCore() { cv::setNumThreads(1); }
    ~OneCore() { cv::setNumThreads(before); }
  } one_core;
  auto in = OpenEvalSequence(o.sequence_dir, "", o.out_dir);  // it makes the poses
  if (!in.ok()) return in.status();
  const SequenceReader& seq = in->seq;
  const LocalFrame frame(seq.origin());
  const PinholeCamera& cam = seq.camera().camera;
  const Rigid3d cam_from_body = seq.camera().cam_from_body;
  const size_t n = o.max_frames > 0 ? std::min(seq.frames().size(), static_cast<size_t>(o.max_frames)) : seq.frames().size();
  if (n == 0) return Status::Error(o.sequence_dir + ": no frames");
  std::vector<double> times;
  for (size_t k = 0; k < n; ++k) times.push_back(seq.frames()[k].timestamp.seconds());
  // GPS/INS in time order, by policy (bad samples skipped and counted).
  std::vector<GpsInsSample> gps = seq.gpsins();
  std::stable_sort(gps.begin(), gps.end(), [](const GpsInsSample& a, const GpsInsSample& b) { return a.timestamp < b.timestamp; });

  std::vector<MethodRun> runs;
  int step = 0;
  const int total = static_cast<int>(n * o.methods.size());
  for (const std::string& method : o.methods) {
    MethodRun run;
    run.name = method;
    run.poses.assign(n, std::nullopt);
    run.status.assign(n, "");
    // Every method through the pipeline's own driver: the GPS/INS fed up to
    // the method's fixed delay past each frame, the stamp's predictions given
    // to the tracker, the stamps taken as they become final.
    stamping::StamperOptions so;
    so.method = method;
    so.iekf = o.iekf;
    so.analytic = o.analytic;
    so.window = o.window;
    auto stamper = stamping::MakeStamper(so, cam, cam_from_body, frame);
    if (!stamper.ok()) return stamper.status();
    stamping::StampingDriver driver(**stamper, seq.mean_frame_interval_s(n));
    for (const auto& s : gps) driver.AddGpsIns(s);
    for (const auto& s : seq.imu()) driver.AddImu(s);  // the sequence's imu.csv, when it has one
    // Online KLT tracks; the offline method's one full bundle adjustment takes SIFT tracks.
    tracking::FeatureTracker tracker(o.tracker, cam);
    tracking::SiftTracker sift(tracking::SiftOptions{}, cam);
    const bool offline = method == "offline";
    auto take = [&](const std::vector<stamping::StampResult>& rs) {
      for (const auto& r : rs) {
        if (r.frame_index >= n) continue;
        if (r.ok) run.poses[r.frame_index] = r.world_from_cam;
        run.status[r.frame_index] = r.status;
      }
    };
    for (size_t k = 0; k < n; ++k) {
      StatusOr<Frame> img = Frame{};
      if ((*stamper)->uses_tracks()) img = seq.ReadFrame(k);
      if (!img.ok()) return img.status();
      const auto t0 = SteadyClock::now();
      const auto predict = driver.BeginFrame(times[k]);
      StatusOr<tracking::TrackedFrame> tf = tracking::TrackedFrame{};
      if (!(*stamper)->uses_tracks()) {
        tf->timestamp = seq.frames()[k].timestamp;
      } else {
        tf = offline ? sift.Track(img->image, img->timestamp) : tracker.Track(img->image, img->timestamp, predict);
      }
      if (!tf.ok()) return tf.status().WithContext("frame " + std::to_string(k));
      tf->frame_index = k;
      take(driver.AddFrame(*tf));
      run.total_ms += std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count();
      if (progress) progress(++step, total);
    }
    const auto t0 = SteadyClock::now();
    take(driver.Flush());
    run.resets = (*stamper)->resets();
    run.chain_fitted = (*stamper)->chain_fitted();
    run.chain_predicted = (*stamper)->chain_predicted();
    run.time_offset = (*stamper)->time_offset();
    run.chain_followed = (*stamper)->chain_followed();
    if (const auto c = (*stamper)->imu_counters(); c && c->accepted + c->rejected > 0) run.imu = c;
    run.imu_bias = (*stamper)->imu_bias();
    run.attitude_bias = (*stamper)->gps_attitude_bias();
    run.total_ms += std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count();
    std::vector<StampedPose> tum;
    for (size_t k = 0; k < n; ++k)
      if (run.poses[k]) tum.push_back({seq.frames()[k].timestamp, *run.poses[k]});
    TD_RETURN_IF_ERROR(WriteTum(o.out_dir + "/poses_" + method + ".tum", tum));
    runs.push_back(std::move(run));
  }

  const std::vector<StampedPose> truth(seq.truth_poses().begin(),
                                       seq.truth_poses().begin() + static_cast<std::ptrdiff_t>(seq.has_truth() ? n : 0));
  // The camera-to-GPS/INS clock offset the sequence was rendered with:
  // frames.csv's stamps against the truth's times (median over the frames).
  double true_offset = NAN;
  if (!truth.empty()) {
    std::vector<double> d;
    for (size_t k = 0; k < n; ++k) d.push_back(seq.frames()[k].timestamp.seconds() - truth[k].timestamp.seconds());
    true_offset = Median(d);
  }
  Json j;
  j.BeginObject();
  j.Key("frames").Value(static_cast<int>(n)).Key("has_truth").Value(!truth.empty());
  j.Key("true_time_offset_s").Value(true_offset);
  j.Key("methods").BeginObject();
  std::vector<PlotSeries> track, alt;
  const cv::Scalar colours[] = {cv::Scalar(30, 30, 220), cv::Scalar(40, 160, 40), cv::Scalar(200, 60, 20)};
  if (!truth.empty()) {
    PlotSeries a{"truth", {}, cv::Scalar(0, 0, 0)}, b{"truth", {}, cv::Scalar(0, 0, 0)};
    for (size_t k = 0; k < n; ++k) {
      a.points.emplace_back(truth[k].world_from_cam.t.x(), truth[k].world_from_cam.t.y());
      b.points.emplace_back(times[k] - times[0], truth[k].world_from_cam.t.z());
    }
    track.push_back(a);
    alt.push_back(b);
  }
  for (size_t r = 0; r < runs.size(); ++r) {
    const Metrics m = Evaluate(runs[r], truth, times);
    j.Key(runs[r].name).BeginObject();
    j.Key("pos_rmse_m").Value(m.pos_rmse).Key("rot_rmse_deg").Value(m.rot_rmse).Key("alt_max_abs_err_m").Value(m.alt_max);
    j.Key("rpe_10s_trans_m").Value(m.rpe_t).Key("rpe_10s_rot_deg").Value(m.rpe_r);
    j.Key("span40_trans_m").Value(m.span_pos).Key("span40_rot_deg").Value(m.span_rot);
    j.Key("ms_per_frame").Value(runs[r].total_ms / static_cast<double>(n)).Key("total_s").Value(runs[r].total_ms / 1000);
    j.Key("frames_stamped").Value(m.stamped).Key("frames_failed").Value(m.failed);
    int flagged = 0;
    for (const auto& s : runs[r].status) flagged += !s.empty() && s != "ok" && s.rfind("GPS/INS only (first", 0) != 0;
    j.Key("frames_flagged").Value(flagged).Key("resets").Value(runs[r].resets);
    if (runs[r].chain_fitted + runs[r].chain_predicted > 0) {
      j.Key("chain_fitted").Value(runs[r].chain_fitted).Key("chain_predicted").Value(runs[r].chain_predicted);
      j.Key("chain_followed_imu").Value(runs[r].chain_followed);
    }
    if (const auto& c = runs[r].imu) {
      j.Key("imu").BeginObject().Key("samples").Value(static_cast<double>(c->accepted)).Key("rejected").Value(static_cast<double>(c->rejected));
      j.Key("pairs_linked").Value(static_cast<double>(c->linked)).Key("pairs_gap").Value(static_cast<double>(c->gaps)).Key("pairs_disagreed").Value(static_cast<double>(c->disagreed));
      j.Key("pairs_probation").Value(static_cast<double>(c->probation));
      if (const auto& b = runs[r].imu_bias) {
        j.Key("gyro_bias_radps").BeginArray().Value(b->first.x()).Value(b->first.y()).Value(b->first.z()).EndArray();
        j.Key("accel_bias_mps2").BeginArray().Value(b->second.x()).Value(b->second.y()).Value(b->second.z()).EndArray();
      }
      j.EndObject();
    }
    if (const auto& b = runs[r].attitude_bias) {
      const Eigen::Vector3d d = *b * (180 / M_PI);
      j.Key("ins_attitude_bias_deg").BeginArray().Value(d.x()).Value(d.y()).Value(d.z()).EndArray();
      LOG(INFO) << "eval motion: " << runs[r].name << ": INS attitude bias at the end (body axes) " << d.transpose() << " deg";
    }
    if (const auto& to = runs[r].time_offset) {
      j.Key("time_offset_s").Value(to->offset_s).Key("time_offset_sigma_s").Value(to->sigma_s);
      j.Key("time_offset_err_s").Value(to->offset_s - true_offset).Key("time_offset_held_at_prior").Value(to->held_at_prior);
      LOG(INFO) << "eval motion: " << runs[r].name << ": time offset " << to->offset_s * 1e3 << " +- " << to->sigma_s * 1e3
                << " ms (truth " << true_offset * 1e3 << " ms)" << (to->held_at_prior ? ", held at its prior" : "");
    }
    j.EndObject();
    LOG(INFO) << "eval motion: " << runs[r].name << ": pos rmse " << m.pos_rmse << " m, rot rmse " << m.rot_rmse
              << " deg, alt max " << m.alt_max << " m, rpe(10 s) " << m.rpe_t << " m / " << m.rpe_r << " deg, "
              << runs[r].total_ms / static_cast<double>(n) << " ms/frame, 40-frame spans " << m.span_pos << " m / " << m.span_rot
              << " deg, " << m.stamped << " stamped, " << m.failed << " failed";
    PlotSeries a{runs[r].name, {}, colours[r % 3]}, b{runs[r].name, {}, colours[r % 3]};
    for (size_t k = 0; k < n; ++k) {
      if (!runs[r].poses[k]) continue;
      a.points.emplace_back(runs[r].poses[k]->t.x(), runs[r].poses[k]->t.y());
      b.points.emplace_back(times[k] - times[0], runs[r].poses[k]->t.z());
    }
    track.push_back(a);
    alt.push_back(b);
  }
  j.EndObject().EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  TD_RETURN_IF_ERROR(WritePlot(o.out_dir + "/trajectory.png", "camera track (world ENU, equal scale)", "east [m]", "north [m]", track,
                               PlotOptions{false, true}));
  TD_RETURN_IF_ERROR(WritePlot(o.out_dir + "/altitude.png", "camera altitude vs truth", "time [s]", "up [m]", alt));
  LOG(INFO) << "wrote " << o.out_dir << "/report.json";
  return Status::Ok();
}

}  // namespace touchdown
