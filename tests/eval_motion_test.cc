// `touchdown eval motion` end to end on a short rendered sequence with noisy
// GPS/INS: every method stamps every frame, and the window and offline
// bundle adjustments beat the raw GPS/INS they start from.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "daemon/eval/eval_motion.h"
#include "sim/render_sequence.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

TEST(EvalMotion, IekfWindowAndOfflineBeatRawGpsInsOnARenderedFlight) {
  const fs::path root = fs::temp_directory_path() / ("td_evalm_" + std::to_string(::getpid()));
  sim::RenderJob job;
  job.world.size_east_m = job.world.size_north_m = 500;
  job.camera = PinholeCamera::FromHorizontalFov(320, 240, 60);
  job.flight.start_north_m = -60;
  job.flight.altitude_agl_m = 100;
  job.frames = 40;
  job.frame_rate_hz = 5;
  job.write_depth = false;
  job.write_truth_rasters = false;
  job.world_yaml = "origin: {lat_deg: 37.0, lon_deg: -122.0, height_m: 0.0}\n";
  ASSERT_TRUE(sim::RenderSequence(job, (root / "seq").string(), true).ok());
  EvalMotionOptions o;
  o.sequence_dir = (root / "seq").string();
  o.out_dir = (root / "out").string();
  o.methods = MotionMethods();
  o.tracker.max_features = 200;
  const Status s = RunEvalMotion(o, {});
  ASSERT_TRUE(s.ok()) << s.message();
  for (const char* f : {"report.json", "poses_gpsins.tum", "poses_iekf.tum", "poses_window.tum", "poses_offline.tum", "trajectory.png", "altitude.png"}) {
    EXPECT_TRUE(fs::exists(root / "out" / f)) << f;
  }
  const YAML::Node r = YAML::LoadFile((root / "out/report.json").string())["methods"];
  const double gps = r["gpsins"]["pos_rmse_m"].as<double>(), gps_rot = r["gpsins"]["rot_rmse_deg"].as<double>();
  for (const char* m : {"iekf", "window", "offline"}) {
    EXPECT_EQ(r[m]["frames_stamped"].as<int>(), 40) << m;
    EXPECT_EQ(r[m]["frames_failed"].as<int>(), 0) << m;
    EXPECT_LT(r[m]["pos_rmse_m"].as<double>(), 0.5 * gps) << m;
    EXPECT_LT(r[m]["rot_rmse_deg"].as<double>(), 0.5 * gps_rot) << m;
    std::printf("eval motion (320x240, 40 frames): %s pos %.3f m rot %.3f deg; gpsins %.3f m %.3f deg\n", m,
                r[m]["pos_rmse_m"].as<double>(), r[m]["rot_rmse_deg"].as<double>(), gps, gps_rot);
  }
  EXPECT_EQ(r["analytic"]["frames_failed"].as<int>(), 0);
  EXPECT_LT(r["analytic"]["alt_max_abs_err_m"].as<double>(), 10.0);
  EXPECT_LT(r["analytic"]["pos_rmse_m"].as<double>(), gps);
  // A method that does not exist is refused by name.
  o.methods = {"kalman"};
  EXPECT_NE(RunEvalMotion(o, {}).message().find("got 'kalman'"), std::string::npos);
  fs::remove_all(root);
}

// Issue 27: the camera stamped late against the GPS/INS clock, on a rendered
// flight through a 60 m turn (in, around, out), and the window estimating the
// offset as a state: GPS/INS-only, recovered within 4 ms at 0 and 20 ms (the
// KLT tracks bias it by 1-3.3 ms: README "The camera clock"), with an honest
// sigma, and the stamps' rotation better than the window's that takes the
// stamps as exact; with the sequence's IMU, within 1 ms (issue 27's target).
TEST(EvalMotion, TheWindowRecoversTheCameraClockOffsetOnARenderedTurn) {
  for (const double offset : {0.0, 0.020}) {
    const fs::path root = fs::temp_directory_path() / ("td_evalm_td_" + std::to_string(::getpid()));
    sim::RenderJob job;
    job.world.size_east_m = job.world.size_north_m = 500;
    job.camera = PinholeCamera::FromHorizontalFov(320, 240, 60);
    job.flight.pattern = sim::FlightOptions::Pattern::kLawnmower;
    job.flight.leg_m = 100;
    job.flight.spacing_m = 120;
    job.flight.turn_radius_m = 60;
    job.flight.start_east_m = -60;
    job.flight.start_north_m = -80;
    job.flight.altitude_agl_m = 120;
    job.frames = 100;
    job.frame_rate_hz = 2.5;
    job.gpsins.position_sigma_m = 1.0;
    job.gpsins.attitude_quat_sigma = 0.0015;
    job.gpsins.camera_time_offset_s = offset;
    job.write_depth = false;
    job.write_truth_rasters = false;
    job.imu.enabled = true;
    job.world_yaml = "origin: {lat_deg: 37.0, lon_deg: -122.0, height_m: 0.0}\n";
    ASSERT_TRUE(sim::RenderSequence(job, (root / "seq").string(), true).ok());
    EvalMotionOptions o;
    o.sequence_dir = (root / "seq").string();
    o.methods = {"window"};
    o.tracker.max_features = 200;
    o.window.gps_position_sigma_m = 1.0;
    o.window.gps_attitude_sigma_rad = 0.003;
    auto run = [&](bool estimate, const std::string& out, bool imu = false) {
      o.window.estimate_time_offset = estimate;
      o.window.imu.enabled = imu;
      o.out_dir = (root / out).string();
      const Status s = RunEvalMotion(o, {});
      EXPECT_TRUE(s.ok()) << s.message();
      return YAML::LoadFile((root / out / "report.json").string());
    };
    const YAML::Node with = run(true, "with"), without = run(false, "without"), imu = run(true, "imu", true);
    const YAML::Node w = with["methods"]["window"];
    const double est = w["time_offset_s"].as<double>(), sigma = w["time_offset_sigma_s"].as<double>();
    const double truth = with["true_time_offset_s"].as<double>();
    const double rot = w["rot_rmse_deg"].as<double>(), rot0 = without["methods"]["window"]["rot_rmse_deg"].as<double>();
    const YAML::Node wi = imu["methods"]["window"];
    const double est_imu = wi["time_offset_s"].as<double>();
    std::printf("eval motion (320x240, 100 frames, a 60 m turn): camera %.1f ms late, estimated %.2f +- %.2f ms; rotation rmse %.4f deg (%.4f not estimated); "
                "with the IMU %.2f +- %.2f ms, %.4f deg\n",
                truth * 1e3, est * 1e3, sigma * 1e3, rot, rot0, est_imu * 1e3, wi["time_offset_sigma_s"].as<double>() * 1e3,
                wi["rot_rmse_deg"].as<double>());
    EXPECT_NEAR(truth, offset, 1e-6);
    EXPECT_NEAR(est, offset, 0.004);
    EXPECT_NEAR(est_imu, offset, 0.001);
    EXPECT_EQ(wi["imu"]["pairs_linked"].as<int>(), 99);
    EXPECT_LT(wi["rot_rmse_deg"].as<double>(), rot);
    EXPECT_GT(sigma, 0);
    EXPECT_LT(sigma, 0.003);
    EXPECT_NEAR(w["time_offset_err_s"].as<double>(), est - truth, 1e-9);
    EXPECT_FALSE(w["time_offset_held_at_prior"].as<bool>());
    EXPECT_FALSE(without["methods"]["window"]["time_offset_s"]) << "no estimate without the option";
    if (offset > 0) {
      EXPECT_LT(rot, rot0);
    }
    fs::remove_all(root);
  }
}

}  // namespace
}  // namespace touchdown
