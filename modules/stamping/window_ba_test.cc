#include "modules/stamping/window_ba.h"

#include "modules/stamping/analytic.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "modules/capture/sequence.h"
#include "modules/stamping/stamping_test_support.h"
#include "sim/render_sequence.h"
#include "sim/trajectory.h"

namespace touchdown::stamping {
namespace {

TEST(WindowStamper, NoisyGpsInsAndTracksGiveMetreLevelPosesAndAJumpIsRejectedAndFlagged) {
  Synthetic s;
  WindowOptions o;
  WindowStamper w(o, s.cam, s.cam_from_body, Frame());
  std::normal_distribution<double> n(0, 1);
  const double dt_gps = 1 / 33.3, fps = 2.5;
  double t_gps = 0;
  std::vector<StampResult> results;
  const int frames = 40, jump_frame = 25;
  for (int k = 0; k < frames; ++k) {
    const double t = k / fps;
    for (; t_gps <= t + o.gps_window_s; t_gps += dt_gps) {  // GPS/INS arrives ahead of the frame it brackets
      Rigid3d wb = s.WorldFromBody(t_gps);
      wb.t += 3.0 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      if (std::abs(t_gps - jump_frame / fps) < 0.25) wb.t.x() += 25;  // a GPS jump around one frame
      const Eigen::Vector3d e = 0.02 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
      ASSERT_TRUE(w.AddGpsIns(SampleOf(t_gps, wb)).ok());
    }
    for (auto& r : w.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.5))) results.push_back(r);
  }
  EXPECT_GT(w.Landmarks().size(), 100u);
  for (auto& r : w.Flush()) results.push_back(r);
  ASSERT_EQ(results.size(), static_cast<size_t>(frames));
  double se = 0, rot = 0;
  for (const auto& r : results) {
    ASSERT_TRUE(r.ok) << r.frame_index << " " << r.status;
    const Rigid3d truth = s.WorldFromCam(r.t_s);
    se += std::pow(PosErr(r.world_from_cam, truth), 2);
    rot += std::pow(RotationAngleDeg(r.world_from_cam.R, truth.R), 2);
    if (r.frame_index == jump_frame) {
      EXPECT_LT(PosErr(r.world_from_cam, truth), 1.5) << "the jump pulled the pose";
      EXPECT_EQ(r.status, "GPS outlier");
    }
  }
  const double pos_rmse = std::sqrt(se / frames), rot_rmse = std::sqrt(rot / frames);
  std::cout << "window: pos rmse " << pos_rmse << " m, rot rmse " << rot_rmse << " deg (GPS/INS: 3 m, 1.1 deg per axis)\n";
  EXPECT_LT(pos_rmse, 1.0);
  EXPECT_LT(rot_rmse, 0.3);
}

// 60 frames of the synthetic flight with noisy GPS/INS (3 m, 0.02 rad,
// 0.05 m/s per sample) and 0.5 px tracks, stamped with these options.
std::vector<StampResult> FlyNoisy(Synthetic& s, const WindowOptions& o, int frames = 60) {
  WindowStamper w(o, s.cam, s.cam_from_body, Frame());
  std::normal_distribution<double> n(0, 1);
  double t_gps = 0;
  std::vector<StampResult> results;
  for (int k = 0; k < frames; ++k) {
    const double t = k / 2.5;
    for (; t_gps <= t + o.gps_window_s; t_gps += 1 / 33.3) {
      Rigid3d wb = s.WorldFromBody(t_gps);
      wb.t += 3.0 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      const Eigen::Vector3d e = 0.02 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
      const Eigen::Vector3d v = s.BodyVelocity(t_gps) + 0.05 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      EXPECT_TRUE(w.AddGpsIns(SampleOf(t_gps, wb, v)).ok());
    }
    for (auto& r : w.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.5))) results.push_back(r);
  }
  for (auto& r : w.Flush()) results.push_back(r);
  EXPECT_EQ(results.size(), static_cast<size_t>(frames));
  return results;
}

TEST(WindowStamper, GpsInsVelocitiesHoldTheRelativeMotion) {
  // The same noisy flight stamped with and without the samples' velocities
  // (0.05 m/s white noise): the displacement between frames 10 apart (4 s)
  // is far closer to the truth with them.
  auto relative_error = [](bool use_velocity) {
    Synthetic s;
    WindowOptions o;
    o.gps_velocity_sigma_mps = use_velocity ? 0.05 : 0.0;
    const std::vector<StampResult> results = FlyNoisy(s, o);
    double se = 0;
    int n_pairs = 0;
    for (size_t k = 20; k + 10 < results.size(); ++k) {  // after start-up (the first solves have no past to hold them)
      const Eigen::Vector3d d = results[k + 10].world_from_cam.t - results[k].world_from_cam.t;
      const Eigen::Vector3d dt = s.WorldFromCam(results[k + 10].t_s).t - s.WorldFromCam(results[k].t_s).t;
      se += (d - dt).squaredNorm();
      ++n_pairs;
    }
    return std::sqrt(se / n_pairs);
  };
  const double with = relative_error(true), without = relative_error(false);
  std::cout << "window: 4-s relative translation error " << with << " m with velocities, " << without << " m without\n";
  EXPECT_LT(with, 0.5 * without);
  EXPECT_LT(with, 0.1);
}

// A weaving flight (turns reversing, banked, the roll and pitch swinging)
// over the synthetic ground, its camera stamped `offset_s`
// late against the GPS/INS clock; GPS/INS of the realistic preset's white
// parts (1 m, 0.17 deg, 0.05 m/s per sample).
struct TurnResult {
  std::vector<StampResult> stamps;
  std::optional<TimeOffsetEstimate> offset;
  double rot_rmse_deg = 0;
  double late_rot_rmse_deg = 0;  // over the second half of the flight
  double solve_ms = 0;           // mean per frame (informative; not asserted)
  double rpe_m = 0, rre_deg = 0;  // relative pose error over 25 frames (10 s): translation, rotation
};
// An IMU on the weaving flight: the true rate and specific force, white noise
// at the tactical unit's densities, constant biases, the samples stamped
// `clock_offset_s` off the GPS/INS clock and ending at `cut_after_s`.
struct TurnImu {
  bool on = false;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d(4e-4, -3e-4, 2e-4);  // [rad/s] (80 deg/h: a consumer unit's turn-on)
  Eigen::Vector3d accel_bias = Eigen::Vector3d(0.02, -0.015, 0.01);  // [m/s^2]
  double cut_after_s = INFINITY;
  double clock_offset_s = 0;
};
// ins_walk: the GPS/INS attitude also carries a random walk of this density
// [rad/sqrt(s)] per body axis (the unit reads R Exp(walk)); its value at the
// end goes to *walk_end.
TurnResult FlyTurn(const WindowOptions& o, double offset_s, int frames = 100, const TurnImu& imu = {}, WindowStamper* keep = nullptr,
                   double ins_walk = 0, Eigen::Vector3d* walk_end = nullptr) {
  Synthetic s;
  // Weaving: heading psi = A sin(W t) (up to 9 deg/s, the turn reversing
  // every 12 s), banked to the turn, at 8 m/s; the track integrated at 1 ms.
  const double A = 0.6, W = 2 * M_PI / 24, v = 8, dt = 1e-3;
  auto heading = [&](double t) { return A * std::sin(W * t); };  // clockwise from north
  auto velocity = [&](double t) { return Eigen::Vector3d(v * std::sin(heading(t)), v * std::cos(heading(t)), 0); };
  std::vector<Eigen::Vector3d> track(1, Eigen::Vector3d(0, -50, 120));
  for (double t = 0; t < frames / 2.5 + 2; t += dt) track.push_back(track.back() + 0.5 * dt * (velocity(t) + velocity(t + dt)));
  auto world_from_body = [&](double t) {
    const double k = std::clamp(t / dt, 0.0, static_cast<double>(track.size() - 2));
    const size_t i = static_cast<size_t>(k);
    const Eigen::Vector3d p = track[i] + (k - static_cast<double>(i)) * (track[i + 1] - track[i]);
    const double bank = std::atan(v * A * W * std::cos(W * t) / 9.81);
    return Rigid3d(EnuFromNed() * NedFromBody(bank + 0.02 * std::sin(0.9 * t), 0.02 * std::cos(0.7 * t), heading(t)), p);
  };
  auto accel = [&](double t) {
    const double h = heading(t), dh = A * W * std::cos(W * t);
    return Eigen::Vector3d(v * std::cos(h) * dh, -v * std::sin(h) * dh, 0);
  };
  std::unique_ptr<WindowStamper> own;
  if (!keep) own = std::make_unique<WindowStamper>(o, s.cam, s.cam_from_body, Frame());
  WindowStamper& w = keep ? *keep : *own;
  std::normal_distribution<double> n(0, 1);
  double t_gps = 0, t_imu = 0;
  std::mt19937_64 imu_rng(11), walk_rng(13);
  Eigen::Vector3d walk = Eigen::Vector3d::Zero();
  const double imu_dt = 1 / 200.0;
  TurnResult out;
  for (int k = 0; k < frames; ++k) {
    const double t = k / 2.5;  // taken at t, stamped t + offset
    for (; imu.on && t_imu <= std::min(t + offset_s + o.gps_window_s, imu.cut_after_s); t_imu += imu_dt) {
      const Rigid3d a = world_from_body(t_imu - 1e-3), b = world_from_body(t_imu), c = world_from_body(t_imu + 1e-3);
      const Eigen::AngleAxisd d(a.R.transpose() * c.R);
      ImuSample m;
      m.timestamp = Timestamp::FromSeconds(t_imu + imu.clock_offset_s);
      const double gn = 2.6e-5 * std::sqrt(200.0), an = 1.4e-4 * std::sqrt(200.0);
      m.gyro_radps = d.angle() * d.axis() / 2e-3 + imu.gyro_bias + gn * Eigen::Vector3d(n(imu_rng), n(imu_rng), n(imu_rng));
      m.accel_mps2 = b.R.transpose() * (accel(t_imu) - Eigen::Vector3d(0, 0, -kGravity)) + imu.accel_bias +
                     an * Eigen::Vector3d(n(imu_rng), n(imu_rng), n(imu_rng));
      EXPECT_TRUE(w.AddImu(m).ok());
    }
    for (; t_gps <= t + offset_s + o.gps_window_s; t_gps += 1 / 33.3) {
      Rigid3d wb = world_from_body(t_gps);
      wb.t += 1.0 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      if (ins_walk > 0) walk += ins_walk * std::sqrt(1 / 33.3) * Eigen::Vector3d(n(walk_rng), n(walk_rng), n(walk_rng));
      const Eigen::Vector3d e = 0.003 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng)) + walk + Eigen::Vector3d(1e-12, 0, 0);
      wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
      const Eigen::Vector3d v = velocity(t_gps) + 0.05 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      EXPECT_TRUE(w.AddGpsIns(SampleOf(t_gps, wb, v)).ok());
    }
    tracking::TrackedFrame f;
    f.frame_index = static_cast<uint64_t>(k);
    f.timestamp = Timestamp::FromSeconds(t + offset_s);
    const Rigid3d cw = (world_from_body(t) * s.cam_from_body.Inverse()).Inverse();
    for (size_t i = 0; i < s.landmarks.size(); ++i) {
      const auto px = s.cam.Project(cw * s.landmarks[i]);
      if (!px || !s.cam.InImage(*px, 5)) continue;
      if (f.features.size() >= 300 && i % 3) continue;
      tracking::Observation ob;
      ob.track_id = i + 1;
      ob.px = *px + 0.5 * Eigen::Vector2d(n(s.rng), n(s.rng));
      ob.xy = s.cam.Unproject(ob.px).head<2>();
      f.features.push_back(ob);
    }
    for (auto& r : w.AddFrame(f)) out.stamps.push_back(r);
    out.solve_ms += w.last_solve_ms() / frames;
  }
  for (auto& r : w.Flush()) out.stamps.push_back(r);
  out.offset = w.time_offset();
  if (walk_end) *walk_end = walk;
  double se = 0, late = 0;
  int n_late = 0;
  for (const auto& r : out.stamps) {
    EXPECT_TRUE(r.ok && r.world_from_cam.t.allFinite()) << r.frame_index << " " << r.status;
    const double e2 = std::pow(RotationAngleDeg(r.world_from_cam.R, (world_from_body(r.t_s - offset_s) * s.cam_from_body.Inverse()).R), 2);
    se += e2;
    if (2 * r.frame_index >= static_cast<uint64_t>(frames)) late += e2, ++n_late;
  }
  out.rot_rmse_deg = std::sqrt(se / std::max<size_t>(1, out.stamps.size()));
  {
    std::vector<StampResult> st = out.stamps;
    std::sort(st.begin(), st.end(), [](const StampResult& a, const StampResult& b) { return a.frame_index < b.frame_index; });
    double sr = 0, stt = 0; int np = 0;
    for (size_t k = 0; k + 25 < st.size(); ++k) {
      auto truth = [&](const StampResult& r) { return world_from_body(r.t_s - offset_s) * s.cam_from_body.Inverse(); };
      const Rigid3d rel = st[k].world_from_cam.Inverse() * st[k + 25].world_from_cam;
      const Rigid3d rel0 = truth(st[k]).Inverse() * truth(st[k + 25]);
      sr += std::pow(RotationAngleDeg(rel.R, rel0.R), 2);
      stt += (rel.t - rel0.t).squaredNorm();
      ++np;
    }
    out.rpe_m = std::sqrt(stt / std::max(1, np));
    out.rre_deg = std::sqrt(sr / std::max(1, np));
  }
  out.late_rot_rmse_deg = std::sqrt(late / std::max(1, n_late));
  return out;
}

WindowOptions TurnOptions() {
  WindowOptions o;
  o.gps_position_sigma_m = 1.0;
  o.gps_attitude_sigma_rad = 0.003;
  o.estimate_time_offset = true;
  return o;
}

TEST(WindowStamper, EstimatesTheCameraClockOffsetOnATurningFlight) {
  for (const double offset : {0.0, 0.010, 0.030}) {
    const TurnResult with = FlyTurn(TurnOptions(), offset);
    WindowOptions off = TurnOptions();
    off.estimate_time_offset = false;
    const TurnResult without = FlyTurn(off, offset);
    ASSERT_TRUE(with.offset.has_value());
    EXPECT_FALSE(without.offset.has_value());
    std::cout << "window: camera clock " << offset * 1e3 << " ms late: estimated " << with.offset->offset_s * 1e3 << " +- "
              << with.offset->sigma_s * 1e3 << " ms; rotation rmse " << with.rot_rmse_deg << " deg (not estimated: "
              << without.rot_rmse_deg << " deg); second half " << with.late_rot_rmse_deg << " deg (" << without.late_rot_rmse_deg
              << "); solve " << with.solve_ms << " ms (" << without.solve_ms << ")\n";
    // 40 s of weaving fix it to about 1 ms (sigma 0.93 ms; 0.9, 1.1 and 0.8 ms off here).
    EXPECT_TRUE(std::isfinite(with.offset->sigma_s));
    EXPECT_LT(with.offset->sigma_s, 0.0015);
    EXPECT_NEAR(with.offset->offset_s, offset, 0.002);
    EXPECT_NEAR(with.offset->offset_s, offset, 3 * with.offset->sigma_s) << "its sigma is honest";
    EXPECT_FALSE(with.offset->held_at_prior);
    if (offset > 0) {
      EXPECT_LT(with.rot_rmse_deg, 0.6 * without.rot_rmse_deg) << "the offset, not estimated, turns the stamps";
    }
  }
}

TEST(WindowStamper, AnOffsetBeyondItsBoundIsHeldAtThePriorAndFlagged) {
  WindowOptions o = TurnOptions();
  o.max_time_offset_s = 0.05;
  o.time_offset_sigma_s = 0.5;  // a loose prior: the estimate goes where the data say (150 ms)
  const TurnResult r = FlyTurn(o, 0.150, 60);
  ASSERT_TRUE(r.offset.has_value());
  EXPECT_TRUE(r.offset->held_at_prior);
  EXPECT_EQ(r.offset->offset_s, 0.0);
  int flagged = 0;
  for (const auto& s : r.stamps) flagged += s.status == "time offset beyond its bound: held at its prior";
  EXPECT_GT(flagged, 30) << "every frame after the estimate was abandoned says so";
}

TEST(WindowStamper, AnImuHoldsTheRotationAndItsBiasesAreEstimated) {
  // The weaving flight with a 20 ms clock offset, once GPS/INS-only and once
  // with an IMU whose gyro and accelerometer carry consumer-grade turn-on
  // biases the window is not told. Measured: rotation rmse 0.015 deg (0.042
  // GPS/INS-only), second half 0.009; offset 20.13 ms; biases to 2 % / 5 %.
  WindowOptions o = TurnOptions();
  const TurnResult gps_only = FlyTurn(o, 0.020);
  TurnImu imu;
  imu.on = true;
  WindowStamper w(o, Synthetic().cam, Synthetic().cam_from_body, Frame());
  const TurnResult with = FlyTurn(o, 0.020, 100, imu, &w);
  const auto bias = w.imu_bias();
  ASSERT_TRUE(bias.has_value());
  std::cout << "window with IMU: rotation rmse " << with.rot_rmse_deg << " deg (GPS/INS only " << gps_only.rot_rmse_deg
            << "); second half " << with.late_rot_rmse_deg << " (" << gps_only.late_rot_rmse_deg << "); time offset "
            << with.offset->offset_s * 1e3 << " ms (" << gps_only.offset->offset_s * 1e3 << "); gyro bias " << bias->first.transpose()
            << " accel bias " << bias->second.transpose() << "; solve " << with.solve_ms << " ms (" << gps_only.solve_ms << ")\n";
  EXPECT_EQ(w.imu_counters().linked, 99u);
  EXPECT_EQ(w.imu_counters().gaps + w.imu_counters().disagreed + w.imu_counters().probation, 0u);
  EXPECT_LT(with.rot_rmse_deg, 0.6 * gps_only.rot_rmse_deg);
  EXPECT_LT(with.late_rot_rmse_deg, 0.02);
  std::cout << "  relative pose over 10 s: " << with.rpe_m << " m, " << with.rre_deg << " deg (GPS/INS only " << gps_only.rpe_m << " m, "
            << gps_only.rre_deg << " deg)\n";
  EXPECT_LT(with.rpe_m, gps_only.rpe_m);
  EXPECT_LT(with.rre_deg, 0.5 * gps_only.rre_deg);
  EXPECT_LT((bias->first - imu.gyro_bias).norm(), 0.2 * imu.gyro_bias.norm());
  EXPECT_LT((bias->second - imu.accel_bias).norm(), 0.5 * imu.accel_bias.norm());
  EXPECT_NEAR(with.offset->offset_s, 0.020, 0.001);
  for (const auto& r : with.stamps) EXPECT_EQ(r.status, "ok") << r.frame_index;
}

TEST(WindowStamper, TheInsAttitudeDriftAsAStateLeavesTheAbsoluteAttitudeToTheImu) {
  // The weaving flight with an IMU, its GPS/INS attitude drifting as a random
  // walk of 0.05 deg/sqrt(s) per axis (5x the realistic preset's 0.6 deg/sqrt(h),
  // so that 40 s show it: 0.3 deg at the end). Without the state the stamps
  // follow the drift; with it the IMU's gravity and the turns' accelerations
  // hold the attitude, and the drift is estimated. Measured: rotation rmse
  // 0.046 deg against 0.212 without (relative over 10 s 0.008 against 0.114);
  // the drift to 0.09 deg of its 0.42 (the heading the least: 0.08 deg).
  WindowOptions o = TurnOptions();
  const double walk = 5 * 0.6 * M_PI / 180 / 60;  // [rad/sqrt(s)]
  TurnImu imu;
  imu.on = true;
  Eigen::Vector3d truth_end;
  const TurnResult plain = FlyTurn(o, 0.020, 100, imu, nullptr, walk, &truth_end);
  o.gps_attitude_walk_rad_per_sqrt_s = walk;
  WindowStamper w(o, Synthetic().cam, Synthetic().cam_from_body, Frame());
  const TurnResult with = FlyTurn(o, 0.020, 100, imu, &w, walk);
  const auto est = w.gps_attitude_bias();
  ASSERT_TRUE(est.has_value());
  std::cout << "window with IMU, INS attitude drifting " << truth_end.norm() * 180 / M_PI << " deg by the end: rotation rmse "
            << with.rot_rmse_deg << " deg with the drift state (" << plain.rot_rmse_deg << " without); drift estimated "
            << (*est * 180 / M_PI).transpose() << " deg, truth " << (truth_end * 180 / M_PI).transpose() << "; relative over 10 s "
            << with.rre_deg << " deg (" << plain.rre_deg << ")\n";
  EXPECT_GT(truth_end.norm() * 180 / M_PI, 0.1) << "the drift is there to be seen";
  EXPECT_LT(with.rot_rmse_deg, 0.5 * plain.rot_rmse_deg);
  EXPECT_LT(with.rot_rmse_deg, 0.07);
  EXPECT_LT(with.rre_deg, 0.25 * plain.rre_deg);
  EXPECT_LT((*est - truth_end).norm(), 0.35 * truth_end.norm()) << "the drift itself is estimated";
  EXPECT_NEAR(with.offset->offset_s, 0.020, 0.001);
  for (const auto& r : with.stamps) EXPECT_EQ(r.status, "ok") << r.frame_index;
}

TEST(WindowStamper, AnImuCutMidFlightOrOnAnotherClockFallsBackToGpsInsOnly) {
  WindowOptions o = TurnOptions();
  const TurnResult gps_only = FlyTurn(o, 0.0, 80);
  {
    // The samples end 16 s into a 32-s flight: the later frames say so and
    // the window goes on as GPS/INS-only, not worse than without an IMU.
    TurnImu imu;
    imu.on = true;
    imu.cut_after_s = 16;
    WindowStamper w(o, Synthetic().cam, Synthetic().cam_from_body, Frame());
    const TurnResult cut = FlyTurn(o, 0.0, 80, imu, &w);
    int flagged = 0;
    for (const auto& r : cut.stamps) {
      EXPECT_TRUE(r.ok) << r.frame_index;
      if (r.t_s > 16.5) {
        EXPECT_EQ(r.status.rfind("IMU gap (GPS/INS only)", 0), 0u) << r.frame_index << " " << r.status;
      }
      flagged += r.status.rfind("IMU gap", 0) == 0;
    }
    EXPECT_GE(flagged, 38);
    EXPECT_GE(w.imu_counters().gaps, 38u);
    EXPECT_GE(w.imu_counters().linked, 38u);
    std::cout << "IMU cut at 16 s: rotation rmse " << cut.rot_rmse_deg << " deg, second half " << cut.late_rot_rmse_deg
              << " (GPS/INS only " << gps_only.late_rot_rmse_deg << ")\n";
    EXPECT_LT(cut.late_rot_rmse_deg, 1.3 * gps_only.late_rot_rmse_deg);
  }
  {
    // The IMU's stamps 3 s off the GPS/INS's: its motion contradicts the
    // GPS/INS's in the turns; those pairs are refused and flagged.
    TurnImu imu;
    imu.on = true;
    imu.clock_offset_s = 3;
    WindowStamper w(o, Synthetic().cam, Synthetic().cam_from_body, Frame());
    const TurnResult off = FlyTurn(o, 0.0, 80, imu, &w);
    int flagged = 0;
    for (const auto& r : off.stamps) flagged += r.status.rfind("IMU disagrees with GPS/INS", 0) == 0;
    std::cout << "IMU clock 3 s off: " << w.imu_counters().disagreed << " pairs refused, " << w.imu_counters().probation << " on probation, " << w.imu_counters().linked
              << " linked; rotation rmse " << off.rot_rmse_deg << " deg (GPS/INS only " << gps_only.rot_rmse_deg << ")\n";
    EXPECT_GT(flagged, 20);
    EXPECT_EQ(static_cast<uint64_t>(flagged), w.imu_counters().disagreed);
    EXPECT_LT(off.rot_rmse_deg, 1.5 * gps_only.rot_rmse_deg);
  }
}

TEST(WindowStamper, BadImuSamplesAreRefusedAndNamed) {
  Synthetic s;
  WindowStamper w(WindowOptions{}, s.cam, s.cam_from_body, Frame());
  ImuSample m;
  m.timestamp = Timestamp::FromSeconds(1);
  m.accel_mps2 = Eigen::Vector3d(0, 0, -kGravity);
  EXPECT_TRUE(w.AddImu(m).ok());
  const Status same = w.AddImu(m);
  EXPECT_NE(same.message().find("not after the previous sample"), std::string::npos) << same.message();
  m.timestamp = Timestamp::FromSeconds(1.005);
  m.gyro_radps.x() = std::nan("");
  EXPECT_NE(w.AddImu(m).message().find("not finite"), std::string::npos);
  m.gyro_radps = Eigen::Vector3d(50, 0, 0);
  EXPECT_NE(w.AddImu(m).message().find("angular rate"), std::string::npos);
  m.gyro_radps.setZero();
  m.accel_mps2 = Eigen::Vector3d(0, 0, 1e4);
  EXPECT_NE(w.AddImu(m).message().find("specific force"), std::string::npos);
  EXPECT_EQ(w.imu_counters().accepted, 1u);
  EXPECT_EQ(w.imu_counters().rejected, 4u);
  WindowOptions bad;
  bad.imu.max_gap_s = 0;
  EXPECT_NE(bad.Validate().message().find("window.imu.max_gap_s"), std::string::npos);
  bad = WindowOptions{};
  bad.imu.noise.gyro_noise_density = -1;
  EXPECT_NE(bad.Validate().message().find("imu.gyro_noise_density"), std::string::npos);
}

TEST(WindowStamper, AGaussMarkovGpsBiasAsAStateDoesNotBendTheRelativeMotion) {
  // The synthetic flight's GPS positions carry a first-order Gauss-Markov bias
  // (sigma 2 m, tau 60 s per axis: 0.23 m of drift per frame interval) on top of
  // 1 m of white noise. Frames 25 apart (10 s): their relative translation
  // (the final stamps, through the consistent chain as in the daemon) with
  // the bias as a state, against the window that takes the GPS as white.
  auto relative_error = [](double bias_sigma, const Eigen::Vector3d& velocity_bias = Eigen::Vector3d::Zero(),
                           double velocity_bias_sigma = 0, int frames = 90) {
    Synthetic s;
    WindowOptions o;
    o.gps_position_sigma_m = 1.0;
    o.gps_bias_sigma_m = bias_sigma;
    o.gps_velocity_bias_sigma_mps = velocity_bias_sigma;
    WindowStamper w(o, s.cam, s.cam_from_body, Frame());
    std::normal_distribution<double> n(0, 1);
    std::mt19937_64 gm_rng(9);
    Eigen::Vector3d bias(2 * n(gm_rng), 2 * n(gm_rng), 2 * n(gm_rng));
    const double dt = 1 / 33.3, a = std::exp(-dt / 60), drive = 2 * std::sqrt(1 - a * a);
    double t_gps = 0;
    std::vector<StampResult> results;
    for (int k = 0; k < frames; ++k) {
      const double t = k / 2.5;
      for (; t_gps <= t + o.gps_window_s; t_gps += dt) {
        for (int i = 0; i < 3; ++i) bias[i] = a * bias[i] + drive * n(gm_rng);
        Rigid3d wb = s.WorldFromBody(t_gps);
        wb.t += bias + Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
        const Eigen::Vector3d e = 0.003 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
        wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
        const Eigen::Vector3d v = s.BodyVelocity(t_gps) + velocity_bias + 0.05 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
        EXPECT_TRUE(w.AddGpsIns(SampleOf(t_gps, wb, v)).ok());
      }
      for (auto& r : w.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.5))) results.push_back(r);
    }
    // The bias itself is barely observable (p + b is what the GPS says; only
    // its zero mean and the velocities part them): finite, not a figure.
    if (bias_sigma > 0) {
      EXPECT_TRUE(w.gps_bias().has_value() && w.gps_bias()->allFinite());
    } else {
      EXPECT_FALSE(w.gps_bias().has_value());
    }
    for (auto& r : w.Flush()) results.push_back(r);
    EXPECT_EQ(results.size(), static_cast<size_t>(frames));
    double se = 0;
    int pairs = 0;
    for (size_t k = 0; k + 25 < results.size(); ++k) {
      const Eigen::Vector3d d = results[k + 25].world_from_cam.t - results[k].world_from_cam.t;
      const Eigen::Vector3d d0 = s.WorldFromCam(results[k + 25].t_s).t - s.WorldFromCam(results[k].t_s).t;
      se += (d - d0).squaredNorm();
      ++pairs;
    }
    return std::sqrt(se / pairs);
  };
  const double with = relative_error(2.0), without = relative_error(0.0);
  std::cout << "window: 10-s relative translation error under a Gauss-Markov GPS bias " << with << " m with the bias state, "
            << without << " m without\n";
  EXPECT_LT(with, 0.75 * without);
  EXPECT_LT(with, 0.2);
  // The velocities biased by 0.03 m/s (0.3 m in 10 s) as well, and the
  // velocity bias a state: 36 s of a straight line cannot tell it from the
  // position bias's drift (it takes minutes and turns: README, "The GPS
  // bias"), and the state must not make it worse.
  const Eigen::Vector3d vb(0.02, -0.02, 0.01);
  const double biased = relative_error(2.0, vb), estimated = relative_error(2.0, vb, 0.05);
  std::cout << "  velocities biased by " << vb.norm() << " m/s: " << biased << " m; the velocity bias a state: " << estimated << " m\n";
  EXPECT_LT(estimated, 1.2 * biased);
}

TEST(WindowStamper, MarginalisingTheFramesThatLeaveBeatsAnchoringThem) {
  // The same noisy flight, the frames leaving the window marginalised (a
  // prior that keeps their information) or held as anchors at their final
  // pose: rotation error after start-up.
  auto rot_rmse = [](bool marginalize) {
    Synthetic s;
    WindowOptions o;
    o.marginalize = marginalize;
    o.chain.enabled = false;  // the window's own stamps
    double se = 0;
    int count = 0;
    for (const auto& r : FlyNoisy(s, o)) {
      if (r.frame_index < 20) continue;
      se += std::pow(RotationAngleDeg(r.world_from_cam.R, s.WorldFromCam(r.t_s).R), 2);
      ++count;
    }
    return std::sqrt(se / std::max(count, 1));
  };
  const double marginalised = rot_rmse(true), anchored = rot_rmse(false);
  std::cout << "window: rotation rmse after start-up " << marginalised << " deg marginalised, " << anchored << " deg anchored\n";
  EXPECT_LT(marginalised, 0.8 * anchored);
}

TEST(WindowStamper, TheConsistentChainHoldsRelativePosesOverAReferenceSpan) {
  // The same noisy flight stamped with and without the chain: each frame's
  // pose relative to a reference up to 40 frames back, as RMFPP folds it in.
  auto span_error = [](bool chain, double* rot_deg) {
    Synthetic s;
    WindowOptions o;
    o.chain.enabled = chain;
    const std::vector<StampResult> r = FlyNoisy(s, o, 80);
    double se = 0, sr = 0;
    int n = 0;
    for (size_t a = 10; a + 20 < r.size(); a += 20) {
      for (size_t k = a + 1; k < std::min(r.size(), a + 40); ++k) {
        const Rigid3d de = r[a].world_from_cam.Inverse() * r[k].world_from_cam;
        const Rigid3d dg = s.WorldFromCam(r[a].t_s).Inverse() * s.WorldFromCam(r[k].t_s);
        const Rigid3d e = dg.Inverse() * de;
        se += e.t.squaredNorm();
        sr += std::pow(RotationAngleDeg(Eigen::Matrix3d::Identity(), e.R), 2);
        ++n;
      }
    }
    *rot_deg = std::sqrt(sr / n);
    return std::sqrt(se / n);
  };
  double rot_chain = 0, rot_window = 0;
  const double pos_chain = span_error(true, &rot_chain), pos_window = span_error(false, &rot_window);
  std::cout << "window: 40-frame span error " << pos_window << " m / " << rot_window << " deg; chained " << pos_chain
            << " m / " << rot_chain << " deg\n";
  // The centres are the velocities' (here 0.16 -> 0.086 m; the window's was
  // 0.20 before the marginal prior kept its weak directions); the rotation,
  // from tracks of 0.5 px on a scene of this size, about the window's (on the
  // rendered sequences the chain's is the better: README "consistent chain").
  EXPECT_LT(pos_chain, 0.6 * pos_window);
  EXPECT_LT(rot_chain, 1.25 * rot_window);
}

TEST(WindowStamper, GpsGapIsBridgedByTracksAndNoPoseIsEverNaN) {
  Synthetic s;
  WindowOptions o;
  WindowStamper w(o, s.cam, s.cam_from_body, Frame());
  std::vector<StampResult> results;
  double t_gps = 0;
  for (int k = 0; k < 30; ++k) {
    const double t = k / 2.5;
    for (; t_gps <= t + o.gps_window_s; t_gps += 1 / 33.3) {
      if (t_gps > 4 && t_gps < 8) continue;  // a 4 s dropout
      ASSERT_TRUE(w.AddGpsIns(SampleOf(t_gps, s.WorldFromBody(t_gps))).ok());
    }
    // A textureless frame in the middle of the gap.
    tracking::TrackedFrame f = s.Observe(static_cast<uint64_t>(k), t, 0.3);
    if (k == 15) f.features.clear();
    for (auto& r : w.AddFrame(f)) results.push_back(r);
  }
  for (auto& r : w.Flush()) results.push_back(r);
  ASSERT_EQ(results.size(), 30u);
  for (const auto& r : results) {
    ASSERT_TRUE(r.ok);
    EXPECT_TRUE(r.world_from_cam.IsFinite());
    EXPECT_LT(PosErr(r.world_from_cam, s.WorldFromCam(r.t_s)), 1.0) << r.frame_index << " " << r.status;
  }
  EXPECT_EQ(results[15].status, "no GPS/INS (predicted)");
  // Bad GPS/INS input is refused by policy and counted.
  GpsInsSample bad = SampleOf(100, s.WorldFromBody(100));
  bad.roll_rad = std::nan("");
  EXPECT_FALSE(w.AddGpsIns(bad).ok());
  EXPECT_FALSE(w.AddGpsIns(SampleOf(1.0, s.WorldFromBody(1.0))).ok());  // out of order
  EXPECT_EQ(w.gps().counters().rejected_nonfinite, 1u);
  EXPECT_EQ(w.gps().counters().rejected_out_of_order, 1u);
}

TEST(WindowStamper, NoGpsInsAtAllMeansNoPoseRatherThanAGuess) {
  Synthetic s;
  WindowStamper w(WindowOptions{}, s.cam, s.cam_from_body, Frame());
  std::vector<StampResult> results;
  for (int k = 0; k < 5; ++k)
    for (auto& r : w.AddFrame(s.Observe(static_cast<uint64_t>(k), k / 2.5, 0.3))) results.push_back(r);
  for (auto& r : w.Flush()) results.push_back(r);
  ASSERT_EQ(results.size(), 5u);
  for (const auto& r : results) {
    EXPECT_FALSE(r.ok);
    EXPECT_EQ(r.status, "no GPS/INS yet");
  }
}

TEST(GpsInsHistory, InterpolatesAndRefusesGaps) {
  GpsInsHistory h(Frame());
  Synthetic s;
  for (double t = 0; t < 2; t += 0.1) ASSERT_TRUE(h.Add(SampleOf(t, s.WorldFromBody(t))).ok());
  const auto p = h.WorldFromBodyAt(0.55);
  ASSERT_TRUE(p.has_value());
  EXPECT_LT((p->t - s.WorldFromBody(0.55).t).norm(), 0.01);
  EXPECT_LT(RotationAngleDeg(p->R, s.WorldFromBody(0.55).R), 0.01);
  EXPECT_FALSE(h.WorldFromBodyAt(5).has_value());
  EXPECT_FALSE(h.WorldFromBodyAt(0.55, 0.05).has_value());  // gap longer than allowed
  EXPECT_FALSE(h.Add(SampleOf(1.9, s.WorldFromBody(1.9))).ok());
  EXPECT_EQ(h.counters().rejected_duplicate, 1u);
}

TEST(GpsInsHistory, DisplacementIntegratesTheVelocitiesAndRefusesGapsAndMissingOnes) {
  GpsInsHistory h(Frame());
  Synthetic s;
  // Velocity (2 + t, 1, 0): displacement over [t0, t1] is exact under the trapezoid rule.
  auto vel = [](double t) { return Eigen::Vector3d(2 + t, 1, 0); };
  for (int i = 0; i <= 20; ++i) ASSERT_TRUE(h.Add(SampleOf(0.1 * i, s.WorldFromBody(0.1 * i), vel(0.1 * i))).ok());
  const auto d = h.DisplacementBetween(0.35, 1.62);
  ASSERT_TRUE(d.has_value());
  const double t0 = 0.35, t1 = 1.62;
  EXPECT_NEAR(d->d.x(), 2 * (t1 - t0) + 0.5 * (t1 * t1 - t0 * t0), 1e-9);
  EXPECT_NEAR(d->d.y(), t1 - t0, 1e-9);
  EXPECT_NEAR(d->d.z(), 0, 1e-12);
  EXPECT_EQ(d->samples, 13);  // 0.4 .. 1.6
  EXPECT_FALSE(h.DisplacementBetween(1.5, 2.5).has_value());  // past the samples
  // A gap, and a sample without velocity (kept for position and attitude).
  ASSERT_TRUE(h.Add(SampleOf(3.0, s.WorldFromBody(3.0), vel(3.0))).ok());
  EXPECT_FALSE(h.DisplacementBetween(1.9, 2.9).has_value());
  ASSERT_TRUE(h.Add(SampleOf(3.1, s.WorldFromBody(3.1))).ok());
  EXPECT_FALSE(h.DisplacementBetween(3.0, 3.1).has_value());
  EXPECT_TRUE(h.WorldFromBodyAt(3.05).has_value());
}

TEST(AnalyticStamper, PolarFactorOrientationAndStackedLeastSquaresBeatRawGpsIns) {
  Synthetic s;
  AnalyticOptions o;
  AnalyticStamper a(o, s.cam, s.cam_from_body, Frame());
  std::normal_distribution<double> n(0, 1);
  double t_gps = 0, se = 0, se_gps = 0, rot = 0, rot_gps = 0, alt = 0;
  const int frames = 30;
  GpsInsHistory raw(Frame());
  for (int k = 0; k < frames; ++k) {
    const double t = k / 2.5;
    for (; t_gps <= t + o.future_frames / 2.5 + 1e-9; t_gps += 1 / 33.3) {
      Rigid3d wb = s.WorldFromBody(t_gps);
      wb.t += 3.0 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      const Eigen::Vector3d e = 0.02 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
      wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
      ASSERT_TRUE(a.AddGpsIns(SampleOf(t_gps, wb)).ok());
      ASSERT_TRUE(raw.Add(SampleOf(t_gps, wb)).ok());
    }
    const StampResult r = a.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.3));
    ASSERT_TRUE(r.ok) << k << " " << r.status;
    const Rigid3d truth = s.WorldFromCam(t), g = *raw.WorldFromBodyAt(t) * s.cam_from_body.Inverse();
    se += std::pow(PosErr(r.world_from_cam, truth), 2);
    se_gps += std::pow(PosErr(g, truth), 2);
    rot += std::pow(RotationAngleDeg(r.world_from_cam.R, truth.R), 2);
    rot_gps += std::pow(RotationAngleDeg(g.R, truth.R), 2);
    alt = std::max(alt, std::abs(r.world_from_cam.t.z() - truth.t.z()));
  }
  std::cout << "analytic: pos rmse " << std::sqrt(se / frames) << " m (GPS/INS " << std::sqrt(se_gps / frames) << "), rot rmse "
            << std::sqrt(rot / frames) << " deg (GPS/INS " << std::sqrt(rot_gps / frames) << "), alt max " << alt << " m\n";
  EXPECT_LT(se, 0.5 * se_gps);
  // Orientation: the E/H rotations over 1.5-degree parallax are about as noisy as the
  // GPS/INS here (they help on rendered terrain: 0.9 vs 1.7 degrees); the polar
  // factor must not make it much worse.
  EXPECT_LT(rot, 2.0 * rot_gps);
  EXPECT_LT(alt, 10.0);  // the seed's analytic method drifted by up to 100 m
  EXPECT_GT(a.Points().size(), 10u);  // sparse points for the reference plane
  // Their heights (single-frame depths over small parallax: noisy) centre on the ground, z = 0 +- 2 m.
  std::vector<double> z;
  for (const auto& p : a.Points()) z.push_back(p.z());
  std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
  EXPECT_LT(std::abs(z[z.size() / 2]), 10.0);  // within 8 % of the 120 m range
}

TEST(AnalyticStamper, ALocationRunningAwayFromThePolynomialFitFallsBackToIt) {
  // The stacked location is held within max_feature_shift_m of the
  // polynomial fit: on good data nothing is flagged; with a gate of 1 mm
  // every frame with past stamps takes the polynomial fit, flagged, and
  // stays within a few metres of the truth.
  for (const double gate : {5.0, 1e-3}) {
    Synthetic s;
    AnalyticOptions o;
    o.max_feature_shift_m = gate;
    AnalyticStamper a(o, s.cam, s.cam_from_body, Frame());
    std::normal_distribution<double> n(0, 1);
    double t_gps = 0;
    int flagged = 0;
    for (int k = 0; k < 15; ++k) {
      const double t = k / 2.5;
      for (; t_gps <= t + o.future_frames / 2.5 + 1e-9; t_gps += 1 / 33.3) {
        Rigid3d wb = s.WorldFromBody(t_gps);
        wb.t += 3.0 * Eigen::Vector3d(n(s.rng), n(s.rng), n(s.rng));
        ASSERT_TRUE(a.AddGpsIns(SampleOf(t_gps, wb)).ok());
      }
      const StampResult r = a.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.3));
      ASSERT_TRUE(r.ok);
      flagged += r.status == "feature location rejected (polynomial fit)";
      EXPECT_LT(PosErr(r.world_from_cam, s.WorldFromCam(t)), 4.0) << k;
    }
    if (gate > 1) EXPECT_EQ(flagged, 0);
    else EXPECT_GE(flagged, 13);
  }
}

}  // namespace
}  // namespace touchdown::stamping
