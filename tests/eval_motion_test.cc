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

}  // namespace
}  // namespace touchdown
