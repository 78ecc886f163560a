// touchdownd's sim mode end to end, at a fast clock on a small camera: the
// vehicle enables, box-searches, the map offers a candidate, the planner
// spirals down to it, holds, is approved by an operator through the monitor's
// HTTP API, descends and lands on a site the simulator's truth mask calls
// safe; no command ever left the envelope.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <thread>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "daemon/mission/sim_mission.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;
namespace http = boost::beast::http;

// A minimal HTTP/1.1 client for the monitor: status code and body.
std::pair<int, std::string> Http(int port, http::verb verb, const std::string& target, const std::string& body = "",
                                 const std::string& auth = "") {
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::socket s(ioc);
  boost::system::error_code ec;
  s.connect({boost::asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)}, ec);
  if (ec) return {0, ec.message()};
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!auth.empty()) req.set(http::field::authorization, auth);
  req.body() = body;
  req.prepare_payload();
  http::write(s, req, ec);
  boost::beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(s, buf, res, ec);
  return {static_cast<int>(res.result_int()), res.body()};
}

// The mission report's planner log, a line each.
std::string PlannerLog(const YAML::Node& report) {
  std::string log;
  for (const auto& l : report["planner_log"]) log += l.as<std::string>() + "\n";
  return log;
}

// The demo world, with a smaller camera, a slower frame rate and a coarser
// terrain grid (test time; the 320-pixel camera's pixels are 0.43 m).
SimMissionOptions TestMission(const fs::path& dir, const std::string& extra_world_yaml = "") {
  std::ifstream in(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/procedural.yaml");
  std::stringstream text;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("camera:", 0) == 0) line = "camera: {width: 320, height: 240, hfov_deg: 60}";
    if (line.find("frame_rate_hz") != std::string::npos) line = "  frame_rate_hz: 2";
    if (line.rfind("  resolution_m: 0.25", 0) == 0) line = "  resolution_m: 0.5";  // a quarter of the world's build time
    text << line << "\n";
  }
  std::ofstream(dir / "world.yaml") << text.str() << extra_world_yaml;
  SimMissionOptions o;
  o.world_yaml = (dir / "world.yaml").string();
  o.out_dir = (dir / "mission").string();
  o.state_dir = (dir / "state").string();
  o.enable_agl_m = 100;
  o.clock_rate = 8;
  o.pace_to_pipeline = true;  // as fast as the pipeline, never faster: the same mission on a loaded or sanitized build
  o.max_mission_s = 900;
  // The 320-pixel camera (test time) sees 0.43 m pixels from 120 m: rightly,
  // no block would vouch for a site (landing.min_fine_known_fraction); this
  // test is of the mission's mechanics, so the resolution rules are off here
  // (its 0.5 m terrain grid renders none of the narrow rocks
  // landing.obstacle_min_radius_m is for, nor could its pixels resolve them).
  o.pipeline.landing.min_fine_known_fraction = 0;
  o.pipeline.landing.obstacle_min_radius_m = 0;
  auto& p = o.planner.planner;
  p.leg_spacing_m = 60;
  p.spiral_radius_m = 30;
  p.spiral_turns = 1;
  p.spiral_points_per_turn = 10;
  p.descent_speed_mps = 2;
  p.final_descent_speed_mps = 0.5;
  return o;
}

TEST(SimMission, LandsOnATruthSafeSiteThroughEveryPhaseApprovedThroughTheMonitor) {
  const fs::path dir = fs::temp_directory_path() / ("td_simm_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  SimMissionOptions o = TestMission(dir);
  o.auto_approve_s = -1;  // the operator approves through the monitor, below
  o.monitor.port = 0;
  o.monitor.token = "t0ken";
  std::atomic<int> port{0};
  o.monitor_started = [&](int p) { port = p; };
  o.pipeline.poses = "truth";
  // The operator: watches /api/status and, at the hold, approves with the token
  // (first without it: refused, and the vehicle keeps holding).
  std::atomic<bool> mission_over{false};
  std::atomic<int> unauthorised{0}, approved{0}, too_early{0};
  std::thread op([&] {
    while (!mission_over.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (port.load() == 0 || approved.load()) continue;
      const auto st = Http(port.load(), http::verb::get, "/api/status");
      // Approving before the hold: 409, the planner did not take it (issue 25: it answered 200 and did nothing).
      if (st.first == 200 && too_early.load() == 0 && st.second.find("\"phase\":\"box-search\"") != std::string::npos) {
        too_early = Http(port.load(), http::verb::post, "/api/operator", "{\"command\": \"approve\"}", "Bearer t0ken").first;
      }
      if (st.first != 200 || st.second.find("\"phase\":\"hold-for-approval\"") == std::string::npos) continue;
      unauthorised = Http(port.load(), http::verb::post, "/api/operator", "{\"command\": \"approve\"}").first;
      approved = Http(port.load(), http::verb::post, "/api/operator", "{\"command\": \"approve\"}", "Bearer t0ken").first;
    }
  });
  const Status s = RunSimMission(o);
  mission_over = true;
  op.join();
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(unauthorised.load(), 401);
  EXPECT_EQ(approved.load(), 200);
  EXPECT_EQ(too_early.load(), 409);
  const YAML::Node r = YAML::LoadFile(o.out_dir + "/report.json");
  const std::string log = PlannerLog(r);
  ASSERT_TRUE(r["landed"].as<bool>()) << log;
  EXPECT_TRUE(r["planner_landed"].as<bool>()) << log;
  EXPECT_TRUE(r["landing_site_truth_safe"].as<bool>()) << r["landing_east_m"].as<double>() << ", " << r["landing_north_m"].as<double>();
  EXPECT_EQ(r["envelope_blocked"].as<int>(), 0);
  EXPECT_GT(r["candidates"].as<int>(), 0);
  EXPECT_EQ(r["stages"]["capture"]["drops"].as<int>(), 0);  // paced: every frame was mapped
  size_t at = 0;
  for (const char* phase : {"-> box-search", "-> spiral", "-> hold-for-approval", "monitor: operator command 1", "-> descent",
                            "-> final-descent", "-> landed"}) {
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

// The same mission on the daemon's own motion stamps (the window and its
// consistent chain), approved by the config: it lands on a truth-safe site,
// and the planner sees the contact, wherever the own-stamp map put the ground
// (tenths of a metre high or low: the final descent aims below it).
// The same mission through MAVLink 2 (issue 24): a simulated PX4 in offboard
// on the pty, the approval the monitor's action (sim.auto_approve_s).
TEST(SimMission, LandsOnATruthSafeSiteThroughMavlink) {
  const fs::path dir = fs::temp_directory_path() / ("td_simm_mav_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  SimMissionOptions o = TestMission(dir);
  o.pipeline.poses = "truth";
  o.auto_approve_s = 2;
  o.monitor.port = 0;  // any free port: ctest runs tests side by side
  o.planner.protocol = link::Protocol::kMavlink;
  // A relative state dir, as config/sim-mavlink.yaml's: the ptys' serial URLs must still be absolute.
  o.state_dir = fs::relative(dir / "state").string();
  ASSERT_TRUE(fs::path(o.state_dir).is_relative());
  const Status s = RunSimMission(o);
  ASSERT_TRUE(s.ok()) << s.message();
  const YAML::Node r = YAML::LoadFile(o.out_dir + "/report.json");
  const std::string log = PlannerLog(r);
  ASSERT_TRUE(r["landed"].as<bool>()) << log;
  EXPECT_TRUE(r["planner_landed"].as<bool>()) << log;
  EXPECT_TRUE(r["landing_site_truth_safe"].as<bool>()) << r["landing_east_m"].as<double>() << ", " << r["landing_north_m"].as<double>();
  const YAML::Node v = r["vehicle_link"];
  EXPECT_EQ(v["protocol"].as<std::string>(), "mavlink");
  EXPECT_EQ(v["bad_crc"].as<int>(), 0);
  EXPECT_GE(v["commands_acked"].as<int>(), 2) << log;  // OFFBOARD, NAV_LAND
  EXPECT_EQ(v["commands_refused"].as<int>(), 0);
  EXPECT_FALSE(v["pilot_override"].as<bool>()) << log;
  EXPECT_GT(v["landing_targets_sent"].as<int>(), 0);
  EXPECT_NE(log.find("MAVLink: the autopilot is in OFFBOARD"), std::string::npos) << log;
  std::cout << "sim mission over MAVLink: landed after " << r["mission_s"].as<double>() << " s, "
            << v["setpoints_sent"].as<int>() << " setpoints, longest setpoint gap " << v["max_setpoint_gap_s"].as<double>() << " s\n";
  fs::remove_all(dir);
}

// The mission on the daemon's own motion stamps (the window), `extra_world`
// appended to the test world: lands, on a truth-safe site (and, with
// `candidates_at_end`, the map still offers candidates when the report is
// written). The report.
YAML::Node LandOnOwnStamps(const std::string& tag, const std::string& extra_world = "", bool candidates_at_end = true) {
  const fs::path dir = fs::temp_directory_path() / (tag + std::to_string(::getpid()));
  fs::create_directories(dir);
  SimMissionOptions o = TestMission(dir, extra_world);
  o.auto_approve_s = 2;
  o.monitor.port = 0;  // any free port: tests run in parallel
  o.pipeline.poses = "window";
  const Status s = RunSimMission(o);
  EXPECT_TRUE(s.ok()) << s.message();
  if (!s.ok()) return YAML::Node();
  const YAML::Node r = YAML::LoadFile(o.out_dir + "/report.json");
  const std::string log = PlannerLog(r);
  EXPECT_TRUE(r["landed"].as<bool>()) << log;
  EXPECT_TRUE(r["planner_landed"].as<bool>()) << log;
  EXPECT_TRUE(r["landing_site_truth_safe"].as<bool>()) << r["landing_east_m"].as<double>() << ", " << r["landing_north_m"].as<double>();
  if (candidates_at_end) {
    EXPECT_GT(r["candidates"].as<int>(), 0);
  }
  std::printf("sim mission on own stamps%s: landed at (%.1f, %.1f) after %.0f s simulated, %d frames\n",
              extra_world.empty() ? "" : (" with " + extra_world.substr(0, extra_world.find('\n'))).c_str(),
              r["landing_east_m"].as<double>(), r["landing_north_m"].as<double>(), r["mission_s"].as<double>(), r["frames"].as<int>());
  fs::remove_all(dir);
  return r;
}

TEST(SimMission, LandsOnATruthSafeSiteOnItsOwnMotionStamps) { LandOnOwnStamps("td_simw_"); }

// The same on a vehicle with an IMU (issue 27): the sim camera samples the
// flight model's motion at 200 Hz with the tactical grade's errors, and the
// window fuses it. Every frame pair after the first is tied by the IMU and
// none disagrees with the GPS/INS: the samples are the motion the frames
// and the GPS/INS come from, in the body axes and on the clock the window
// expects (a sign, axis or time error would show as disagreements; before
// the flight model's attitude had a loop, its stepped bank read as 22 rad/s
// and 705 of 770 pairs disagreed).
TEST(SimMission, LandsOnItsOwnMotionStampsWithAnImu) {
  // Not asked of this run: candidates left at the end. Under ThreadSanitizer's
  // timing one run landed truth-safe and then had none: the low batches of
  // the spirals and the hover were refused for tilts of 2.9-4.2 deg against
  // the map and the rest wore the sites down (issue 21's low-batch tilt).
  const YAML::Node r = LandOnOwnStamps("td_simi_", "imu: {enabled: true}\n", /*candidates_at_end=*/false);
  ASSERT_TRUE(r && r["imu"]) << "no imu object in the report";
  const double samples = r["imu"]["samples"].as<double>(), linked = r["imu"]["pairs_linked"].as<double>();
  const double disagreed = r["imu"]["pairs_disagreed"].as<double>(), gaps = r["imu"]["pairs_gap"].as<double>();
  const int frames = r["frames"].as<int>();
  // 200 Hz over the flown frames' span (2 frames/s).
  EXPECT_GT(samples, 0.9 * 200 * (frames - 1) / 2.0);
  EXPECT_EQ(r["imu"]["rejected"].as<double>(), 0);
  EXPECT_GE(linked, 0.9 * (frames - 1));
  EXPECT_LE(disagreed, 0.02 * frames);
  EXPECT_EQ(gaps, 0);
  std::printf("  %.0f IMU samples, %.0f pairs linked, %.0f disagreed, %.0f probation\n", samples, linked, disagreed,
              r["imu"]["pairs_probation"].as<double>());
}

}  // namespace
}  // namespace touchdown
