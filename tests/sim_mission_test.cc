// touchdownd's sim mode end to end, at a fast clock on a small camera: the
// vehicle enables, box-searches, the map offers a candidate, the planner
// spirals down to it, holds, is approved, descends and lands on a site the
// simulator's truth mask calls safe; no command ever left the envelope.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "daemon/sim_mission.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

TEST(SimMission, LandsOnATruthSafeSiteThroughEveryPhase) {
  const fs::path dir = fs::temp_directory_path() / ("td_simm_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  // The demo world, with a smaller camera and a slower frame rate (test time).
  std::ifstream in(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/procedural.yaml");
  std::stringstream text;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("camera:", 0) == 0) line = "camera: {width: 320, height: 240, hfov_deg: 60}";
    if (line.find("frame_rate_hz") != std::string::npos) line = "  frame_rate_hz: 2";
    text << line << "\n";
  }
  std::ofstream(dir / "world.yaml") << text.str();
  SimMissionOptions o;
  o.world_yaml = (dir / "world.yaml").string();
  o.out_dir = (dir / "mission").string();
  o.state_dir = (dir / "state").string();
  o.enable_agl_m = 100;
  o.clock_rate = 8;
  o.auto_approve_s = 2;
  o.max_mission_s = 900;
  o.pipeline.poses = "truth";
  auto& p = o.planner.planner;
  p.leg_spacing_m = 60;
  p.spiral_radius_m = 30;
  p.spiral_turns = 1;
  p.spiral_points_per_turn = 10;
  p.descent_speed_mps = 2;
  p.final_descent_speed_mps = 0.5;
  const Status s = RunSimMission(o);
  ASSERT_TRUE(s.ok()) << s.message();
  const YAML::Node r = YAML::LoadFile(o.out_dir + "/report.json");
  std::string log;
  for (const auto& l : r["planner_log"]) log += l.as<std::string>() + "\n";
  ASSERT_TRUE(r["landed"].as<bool>()) << log;
  EXPECT_TRUE(r["landing_site_truth_safe"].as<bool>()) << r["landing_east_m"].as<double>() << ", " << r["landing_north_m"].as<double>();
  EXPECT_EQ(r["envelope_blocked"].as<int>(), 0);
  EXPECT_GT(r["candidates"].as<int>(), 0);
  size_t at = 0;
  for (const char* phase : {"-> box-search", "-> spiral", "-> hold-for-approval", "-> descent", "-> final-descent", "-> landed"}) {
    const size_t k = log.find(phase, at);
    ASSERT_NE(k, std::string::npos) << phase << " missing or out of order:\n" << log;
    at = k;
  }
  for (const char* f : {"report.json", "map.png", "map.tif", "candidates.json", "poses.tum", "truth/dem.tif", "truth/safe_mask.tif"}) {
    EXPECT_TRUE(fs::exists(o.out_dir + "/" + f)) << f;
  }
  EXPECT_TRUE(fs::exists(o.state_dir + "/map.tdmap"));
  std::printf("sim mission: landed at (%.1f, %.1f) after %.0f s simulated, %d frames\n", r["landing_east_m"].as<double>(),
              r["landing_north_m"].as<double>(), r["mission_s"].as<double>(), r["frames"].as<int>());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace touchdown
