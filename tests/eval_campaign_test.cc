// `touchdown eval campaign`: the worlds it draws (repeatable, spread over
// every axis the issue names, renderable by construction) and what it does
// with a world it cannot render (redrawn, counted, reported with the command
// that reproduces it; the campaign goes on and still writes its report).

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <gtest/gtest.h>

#include "daemon/eval/eval_campaign.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

TEST(CampaignDraw, IsRepeatableAndSpreadsOverEveryAxis) {
  const std::vector<CampaignDem> dems = {{"/data/a.dt1", true, 0.37, 6.68}, {"/data/b.tif", true, 45.0, 7.0}};
  std::set<int> supersample, bits;
  std::set<std::string> filters, kinds, dem_paths;
  double alt_lo = 1e9, alt_hi = 0, noise_lo = 1e9, noise_hi = 0, below_134 = 0;
  bool linear_gamma = false, display_gamma = false;
  for (int i = 0; i < 36; ++i) {
    auto a = DrawCampaignWorld(7, i, 0, 80, dems);
    auto b = DrawCampaignWorld(7, i, 0, 80, dems);
    auto redraw = DrawCampaignWorld(7, i, 1, 80, dems);
    ASSERT_TRUE(a.ok()) << a.status().message();
    ASSERT_TRUE(b.ok() && redraw.ok());
    EXPECT_EQ(a->job.world_yaml, b->job.world_yaml);       // the seed fixes the world
    EXPECT_NE(a->job.world_yaml, redraw->job.world_yaml);  // a redraw is another world
    const sim::RenderJob& j = a->job;
    EXPECT_TRUE(j.Validate().ok());
    EXPECT_EQ(j.frames, 80);
    kinds.insert(a->kind);
    EXPECT_EQ(a->kind == "dem", i % 6 == 5) << i;
    if (a->kind == "dem") dem_paths.insert(j.world.dem_path);
    const double alt = j.flight.altitude_agl_m;
    alt_lo = std::min(alt_lo, alt), alt_hi = std::max(alt_hi, alt);
    below_134 += alt < 134;
    noise_lo = std::min(noise_lo, j.image.noise_sigma), noise_hi = std::max(noise_hi, j.image.noise_sigma);
    supersample.insert(j.image.supersample);
    bits.insert(j.image.bit_depth);
    filters.insert(j.image.texture_filter);
    (j.image.gamma == 1.0 ? linear_gamma : display_gamma) = true;
    // The world holds the whole track and the footprint's half-diagonal (0.72 x altitude) around it.
    const double track = j.frames * j.flight.speed_mps / j.frame_rate_hz;
    EXPECT_GE(j.world.size_east_m, track + 2 * 0.72 * alt + 60) << i;
    // A reference covers about 0.6 of the along-track footprint (at least 12 frames, at most 40).
    const double step = j.flight.speed_mps / j.frame_rate_hz;
    if (a->frames_per_reference > 12) {
      EXPECT_LE(a->frames_per_reference * step, 0.6 * 0.866 * alt + 0.5 * step) << i;
    }
    EXPECT_GE(a->frames_per_reference, 12);
    EXPECT_LE(a->frames_per_reference, 40);
    EXPECT_EQ(a->reference_stride, a->frames_per_reference / 2);
  }
  EXPECT_GE(alt_lo, 60);
  EXPECT_LE(alt_hi, 300);
  EXPECT_LT(alt_lo, 80);
  EXPECT_GT(alt_hi, 220);
  EXPECT_GE(below_134, 10);
  EXPECT_LT(noise_lo, 1.0);
  EXPECT_GT(noise_hi, 2.5);
  EXPECT_EQ(supersample, (std::set<int>{1, 2, 3, 4}));
  EXPECT_EQ(bits, (std::set<int>{8, 16}));
  EXPECT_EQ(filters, (std::set<std::string>{"bilinear", "trilinear"}));
  EXPECT_TRUE(linear_gamma && display_gamma);
  EXPECT_EQ(kinds.size(), 2u);
  EXPECT_EQ(dem_paths.size(), 2u);  // the DEMs in turn
  // Without DEMs every world is procedural.
  for (int i = 0; i < 12; ++i) EXPECT_EQ(DrawCampaignWorld(7, i, 0, 80, {})->kind, "procedural");
}

TEST(CampaignOptions, BadInputNamesTheProblem) {
  EvalCampaignOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.worlds = 0;
  EXPECT_NE(o.Validate().message().find("--worlds must be in [1, 10000]"), std::string::npos);
  o = {};
  o.poses = "gps";
  EXPECT_NE(o.Validate().message().find("--poses must be truth or window, got 'gps'"), std::string::npos);
  o = {};
  o.frames = 10;
  EXPECT_NE(o.Validate().message().find("--frames must be in [24, 2000]"), std::string::npos);
  EXPECT_NE(ParseCampaignDem("/nonexistent/x.dt1").status().message().find("/nonexistent/x.dt1"), std::string::npos);
  EXPECT_NE(ParseCampaignDem("/nonexistent/x.dt1@north,east").status().message().find("LAT,LON"), std::string::npos);
  EXPECT_NE(ParseCampaignDem("@1,2").status().message().find("PATH"), std::string::npos);
}

// World 5 is a DEM world; its DEM is missing, so every draw fails to
// render: redrawn max_redraws times, then reported failed with the command
// that reproduces it, and the campaign still writes its report.
TEST(Campaign, AWorldThatCannotRenderIsRedrawnCountedAndReported) {
  const fs::path out = fs::temp_directory_path() / ("td_campaign_" + std::to_string(::getpid()));
  EvalCampaignOptions o;
  o.out_dir = out.string();
  o.worlds = 1;
  o.first = 5;
  o.frames = 24;
  o.max_redraws = 2;
  o.dems = {{"/nonexistent/dem.tif", true, 10.0, 20.0}};
  std::vector<std::string> lines;
  const Status s = RunEvalCampaign(o, {}, [&](const std::string& l) { lines.push_back(l); });
  ASSERT_TRUE(s.ok()) << s.message();
  std::ifstream in(out / "campaign.json");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string json = ss.str();
  EXPECT_NE(json.find("\"worlds_failed\":1"), std::string::npos) << json;
  EXPECT_NE(json.find("\"redraws\":2"), std::string::npos) << json;
  EXPECT_NE(json.find("cannot render after 3 draws"), std::string::npos) << json;
  EXPECT_NE(json.find("/nonexistent/dem.tif"), std::string::npos) << json;
  EXPECT_NE(json.find("touchdown eval campaign --seed 1 --first 5 --worlds 1"), std::string::npos) << json;
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines.back().find("FAILED"), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "worlds.csv"));
  EXPECT_TRUE(fs::exists(out / "reliability.png"));
  fs::remove_all(out);
}

}  // namespace
}  // namespace touchdown
