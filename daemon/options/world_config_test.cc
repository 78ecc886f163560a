#include "daemon/options/world_config.h"

#include "daemon/options/planner_config.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

namespace touchdown {
namespace {
namespace fs = std::filesystem;

std::string Write(const std::string& text) {
  const std::string path = (fs::temp_directory_path() / ("td_world_" + std::to_string(::getpid()) + ".yaml")).string();
  std::ofstream(path) << text;
  return path;
}

TEST(WorldConfig, ShippedWorldsLoadAndRoundTrip) {
  for (const char* name : {"procedural.yaml", "dem-example.yaml"}) {
    const std::string path = std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/" + name;
    auto job = LoadRenderJob(path);
    ASSERT_TRUE(job.ok()) << name << ": " << job.status().message();
    // The effective YAML reads back to the same job.
    auto again = LoadRenderJob(Write(RenderJobToYaml(*job)));
    ASSERT_TRUE(again.ok()) << again.status().message();
    EXPECT_EQ(RenderJobToYaml(*again), RenderJobToYaml(*job));
  }
  auto job = LoadRenderJob(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/procedural.yaml");
  EXPECT_TRUE(job->world.target.enabled);
  EXPECT_EQ(job->camera.width(), 640);
  EXPECT_TRUE(job->Validate().ok()) << job->Validate().message();
}

TEST(WorldConfig, UnknownKeysAndBadValuesAreNamed) {
  auto j = LoadRenderJob(Write("terrain: {size_mm: [1, 2]}\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("unknown key 'terrain.size_mm'"), std::string::npos) << j.status().message();
  j = LoadRenderJob(Write("flight: {speed_mps: fast}\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("flight.speed_mps must be a finite number"), std::string::npos);
  j = LoadRenderJob(Write("flight: {pattern: zigzag}\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("flight.pattern"), std::string::npos);
  j = LoadRenderJob(Write("terrain: {size_m: [1000]}\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("terrain.size_m must be a list of 2"), std::string::npos);
  j = LoadRenderJob(Write("bogus: 1\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("unknown key 'bogus'"), std::string::npos);
  j = LoadRenderJob(Write("terrain: [1, 2]\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("terrain must be a map"), std::string::npos);
  j = LoadRenderJob(Write("flight: {frames: 2.5}\n"));
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("flight.frames must be an integer"), std::string::npos);
  j = LoadRenderJob("/nonexistent/world.yaml");
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("/nonexistent/world.yaml"), std::string::npos);
  // Out-of-range values pass parsing and are caught by validation with the key's name.
  j = LoadRenderJob(Write("flight: {altitude_agl_m: -5}\n"));
  ASSERT_TRUE(j.ok());
  EXPECT_NE(j->Validate().message().find("flight.altitude_agl_m"), std::string::npos);
}

TEST(WorldConfig, RelativeDemPathIsResolvedAgainstTheYamlFolder) {
  const fs::path dir = fs::temp_directory_path() / ("td_cfg_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "w.yaml") << "terrain: {dem: data/x.dt1}\n";
  auto j = LoadRenderJob((dir / "w.yaml").string());
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->world.dem_path, (dir / "data/x.dt1").string());
  fs::remove_all(dir);
}

TEST(PlannerConfig, ShippedFileHoldsExactlyTheDefaults) {
  auto o = LoadPlannerStageConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/planner.yaml");
  ASSERT_TRUE(o.ok()) << o.status().message();
  const PlannerStageOptions d;
  const planner::PlannerOptions& p = o->planner;
  EXPECT_EQ(p.leg_spacing_m, d.planner.leg_spacing_m);
  EXPECT_EQ(p.spiral_points_per_turn, d.planner.spiral_points_per_turn);
  EXPECT_EQ(p.state_hold_timeout_s, d.planner.state_hold_timeout_s);
  EXPECT_EQ(p.state_abort_timeout_s, d.planner.state_abort_timeout_s);
  EXPECT_EQ(p.geofence_radius_m, d.planner.geofence_radius_m);
  EXPECT_EQ(p.max_yaw_rate_rps, d.planner.max_yaw_rate_rps);
  EXPECT_EQ(o->serial.baud, d.serial.baud);
  EXPECT_EQ(o->serial.device, "/dev/ttyS1");
  EXPECT_FALSE(o->enable_ground_height_m.has_value());
  EXPECT_TRUE(o->Validate().ok()) << o->Validate().message();
}

TEST(PlannerConfig, BadKeysAndValuesNameTheKey) {
  auto o = LoadPlannerStageConfig(Write("planner:\n  cruise_speed_mps: fast\n"));
  ASSERT_FALSE(o.ok());
  EXPECT_NE(o.status().message().find("planner.cruise_speed_mps"), std::string::npos) << o.status().message();
  o = LoadPlannerStageConfig(Write("link:\n  parity: even\n"));
  ASSERT_FALSE(o.ok());
  EXPECT_NE(o.status().message().find("link.parity"), std::string::npos) << o.status().message();
  o = LoadPlannerStageConfig(Write("planner:\n  cruise_speed_mps: 30\nlink:\n  device: /dev/ttyS0\n"));
  ASSERT_TRUE(o.ok());
  EXPECT_NE(o->Validate().message().find("max_speed_mps"), std::string::npos) << o->Validate().message();
  o = LoadPlannerStageConfig(Write("planner:\n  ground_height_m: 312.5\nother_section: {a: 1}\n"));
  ASSERT_TRUE(o.ok()) << o.status().message();  // other sections belong to other readers
  EXPECT_DOUBLE_EQ(o->enable_ground_height_m.value_or(-1), 312.5);
}

}  // namespace
}  // namespace touchdown
