// `touchdown eval altitude-sweep`: the power-law fit it reports, its bad
// input, and a three-altitude smoke sweep at test size (structure and
// finite values; the exponents are an eval, README "Accuracy against altitude").

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "daemon/eval/eval_altitude.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

TEST(PowerLawFit, RecoversTheExponentWithAnIntervalThatHoldsIt) {
  std::vector<double> z = {50, 100, 200, 300, 500}, quadratic, linear;
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 0.05);
  for (double r : z) {
    quadratic.push_back(1e-4 * r * r);
    linear.push_back(2e-4 * r * std::exp(n(rng)));
  }
  const PowerLawFit q = FitPowerLaw(z, quadratic);
  EXPECT_EQ(q.points, 5);
  EXPECT_NEAR(q.slope, 2.0, 1e-9);
  EXPECT_NEAR(q.hi - q.lo, 0.0, 1e-6);
  const PowerLawFit l = FitPowerLaw(z, linear);
  EXPECT_NEAR(l.slope, 1.0, 0.1);
  EXPECT_LT(l.lo, 1.0);
  EXPECT_GT(l.hi, 1.0);
  EXPECT_LT(l.hi - l.lo, 0.4);
  // Non-positive or non-finite points are left out; two points give a slope, no interval.
  const PowerLawFit two = FitPowerLaw({50, 100, 200}, {1e-2, 4e-2, NAN});
  EXPECT_EQ(two.points, 2);
  EXPECT_NEAR(two.slope, 2.0, 1e-9);
  EXPECT_TRUE(std::isnan(two.lo));
  EXPECT_TRUE(std::isnan(FitPowerLaw({50}, {1e-2}).slope));
}

TEST(AltitudeSweep, BadOptionsAreNamed) {
  EvalAltitudeOptions o;
  EXPECT_NE(o.Validate().message().find("--world"), std::string::npos);
  o.world_yaml = "w.yaml";
  EXPECT_TRUE(o.Validate().ok());
  auto named = [&](EvalAltitudeOptions bad, const std::string& what) {
    const Status s = bad.Validate();
    EXPECT_FALSE(s.ok()) << what;
    EXPECT_NE(s.message().find(what), std::string::npos) << s.message();
  };
  EvalAltitudeOptions b = o;
  b.altitudes_m = {100};
  named(b, "--altitudes");
  b = o;
  b.altitudes_m = {100, -5};
  named(b, "--altitudes");
  b = o;
  b.poses = "gpsins";
  named(b, "--poses");
  b = o;
  b.span_fraction = 1.5;
  named(b, "--span-fraction");
  b = o;
  b.frame_rate_hz = 0;
  named(b, "--fps");
  // A world that cannot be read fails before any flight, naming it.
  b = o;
  b.world_yaml = "/nonexistent/w.yaml";
  b.out_dir = (fs::temp_directory_path() / ("td_alt_bad_" + std::to_string(::getpid()))).string();
  const Status s = RunEvalAltitudeSweep(b, {}, {});
  EXPECT_NE(s.message().find("/nonexistent/w.yaml"), std::string::npos) << s.message();
  fs::remove_all(b.out_dir);
}

// Three low altitudes over the demo world with a 320 x 240 camera and a
// 0.5 m terrain grid (test time).
TEST(AltitudeSweep, ThreeAltitudesGiveEveryFigureAndTheReports) {
  const fs::path dir = fs::temp_directory_path() / ("td_alt_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ifstream in(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/procedural.yaml");
  std::stringstream text;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("camera:", 0) == 0) line = "camera: {width: 320, height: 240, hfov_deg: 60}";
    if (line.rfind("  resolution_m: 0.25", 0) == 0) line = "  resolution_m: 0.5";
    text << line << "\n";
  }
  std::ofstream(dir / "world.yaml") << text.str();
  EvalAltitudeOptions o;
  o.world_yaml = (dir / "world.yaml").string();
  o.out_dir = (dir / "sweep").string();
  o.altitudes_m = {80, 40, 60};
  o.references = 1;
  o.min_track_m = 0;
  o.terrain_resolution_m = 0.5;
  std::vector<AltitudeRow> rows;
  int progress = 0;
  const Status s = RunEvalAltitudeSweep(o, [&](int done, int) { progress = done; }, {}, &rows);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(progress, 3);
  ASSERT_EQ(rows.size(), 3u);
  for (size_t k = 0; k < rows.size(); ++k) {
    const AltitudeRow& r = rows[k];
    EXPECT_TRUE(r.error.empty()) << r.error;
    EXPECT_DOUBLE_EQ(r.altitude_m, 40.0 + 20.0 * k);  // sorted
    // The span is 0.6 of the along-track footprint (0.866 x AGL): the baseline grows with the altitude.
    EXPECT_NEAR(r.baseline_m, 0.6 * 0.866 * r.altitude_m, 1.5 + 1e-9);  // frames 1 m apart
    EXPECT_NEAR(r.range_m, r.altitude_m, 0.15 * r.altitude_m);  // terrain relief under the line
    for (double v : {r.rmfpp_abs_err_m, r.rmfpp_sigma_m, r.sigma_ratio, r.sgbm_fixed_abs_err_m, r.sgbm_dynamic_abs_err_m,
                     r.elev_rmse_m, r.pixel_footprint_m}) {
      EXPECT_TRUE(std::isfinite(v) && v > 0) << r.altitude_m << " m: " << v;
    }
    EXPECT_LT(r.rmfpp_abs_err_m, r.sgbm_fixed_abs_err_m);  // the carried 1 m pair is the worst
    EXPECT_FALSE(r.certifies.empty());
  }
  const YAML::Node j = YAML::LoadFile(o.out_dir + "/altitude_sweep.json");
  EXPECT_EQ(j["altitudes"].size(), 3u);
  EXPECT_EQ(j["fits"]["rmfpp"]["altitudes"].as<int>(), 3);
  EXPECT_TRUE(std::isfinite(j["fits"]["sgbm_fixed"]["slope"].as<double>()));
  for (const char* f : {"altitude_sweep.csv", "altitude_sweep.md", "error_vs_range.png", "alt_40m/world.yaml",
                        "alt_60m/depth/report.json", "alt_80m/landing/report.json"}) {
    EXPECT_TRUE(fs::exists(o.out_dir + "/" + f)) << f;
  }
  EXPECT_FALSE(fs::exists(o.out_dir + "/alt_40m/seq/frames"));  // deleted once judged
  fs::remove_all(dir);
}

}  // namespace
}  // namespace touchdown
