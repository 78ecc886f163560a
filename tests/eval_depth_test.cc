// `touchdown eval depth` end to end on a small rendered sequence: the files
// of the contract exist and hold sane figures; without truth/ it still runs.

#include <cstdio>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "daemon/eval/eval_depth.h"
#include "sim/render_sequence.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

double JsonNumber(const std::string& json, const std::string& method, const std::string& key) {
  const size_t m = json.find("\"" + method + "\"");
  const size_t k = json.find("\"" + key + "\":", m);
  return std::stod(json.substr(k + key.size() + 3));
}

TEST(EvalDepth, WritesTheContractFilesWithAndWithoutTruth) {
  const fs::path root = fs::temp_directory_path() / ("td_evald_" + std::to_string(::getpid()));
  sim::RenderJob job;
  job.world.size_east_m = job.world.size_north_m = 400;
  job.world.obstacles = {2, 20, 40, 3, 15};
  job.camera = PinholeCamera::FromHorizontalFov(320, 240, 60);
  job.flight.start_north_m = -60;
  job.frames = 14;
  job.world_yaml = "origin: {lat_deg: 37.0, lon_deg: -122.0, height_m: 0.0}\n";
  ASSERT_TRUE(sim::RenderSequence(job, (root / "seq").string(), true).ok());
  EvalDepthOptions o;
  o.sequence_dir = (root / "seq").string();
  o.out_dir = (root / "out").string();
  o.frames_per_reference = 10;
  const Status s = RunEvalDepth(o, {});
  ASSERT_TRUE(s.ok()) << s.message();
  for (const char* f : {"report.json", "references.csv", "error_vs_range.png", "reference_depth.png", "reference_error.png",
                        "depth/000000.tiff"}) {
    EXPECT_TRUE(fs::exists(root / "out" / f)) << f;
  }
  const std::string report = Slurp((root / "out/report.json").string());
  EXPECT_NE(report.find("\"references\":1"), std::string::npos) << report;  // 14 frames: references at 0 (5 cannot complete)
  const double rel = JsonNumber(report, "rmfpp", "median_rel_err");
  const double sgbm_fixed = JsonNumber(report, "sgbm_fixed", "median_rel_err");
  std::printf("eval depth (320x240, 10 frames): rmfpp %.5f, sgbm_fixed %.5f\n", rel, sgbm_fixed);
  EXPECT_GT(rel, 0);
  EXPECT_LT(rel, 0.005);
  EXPECT_LT(rel, sgbm_fixed);
  // One row per reference, with its own RMFPP error (the report's, with one reference) and coverage.
  const std::string refs = Slurp((root / "out/references.csv").string());
  ASSERT_EQ(refs.rfind("reference_frame,first_frame,last_frame,rmfpp_median_rel_err,rmfpp_coverage\n0,0,9,", 0), 0u) << refs;
  double ref_rel = 0, ref_cov = 0;
  ASSERT_EQ(std::sscanf(refs.c_str() + refs.find("0,0,9,"), "0,0,9,%lf,%lf", &ref_rel, &ref_cov), 2) << refs;
  EXPECT_NEAR(ref_rel, rel, 1e-5 + 1e-3 * rel);
  EXPECT_GT(ref_cov, 0.5);
  EXPECT_LE(ref_cov, 1.0);

  // The same sequence without truth/: runs, reports timings, says so.
  fs::copy(root / "seq", root / "notruth", fs::copy_options::recursive);
  fs::remove_all(root / "notruth/truth");
  o.sequence_dir = (root / "notruth").string();
  o.out_dir = (root / "out2").string();
  o.poses = (root / "seq/truth/poses.tum").string();
  const Status s2 = RunEvalDepth(o, {});
  ASSERT_TRUE(s2.ok()) << s2.message();
  const std::string report2 = Slurp((root / "out2/report.json").string());
  EXPECT_NE(report2.find("\"truth\":false"), std::string::npos);
  EXPECT_NE(report2.find("error metrics not computed"), std::string::npos);
  EXPECT_EQ(report2.find("median_rel_err"), std::string::npos);
  EXPECT_EQ(Slurp((root / "out2/references.csv").string()),
            "reference_frame,first_frame,last_frame,rmfpp_median_rel_err,rmfpp_coverage\n0,0,9,,\n");
  // --poses truth without truth/ is an error naming the need.
  o.poses = "truth";
  EXPECT_NE(RunEvalDepth(o, {}).message().find("needs truth/poses.tum"), std::string::npos);
  // References whose last frame no longer sees them (here: stamps that fly
  // 100 m per frame) leave nothing to score: an error naming the cause, not
  // a report of nulls.
  {
    std::ifstream in((root / "seq/truth/poses.tum").string());
    std::ofstream out((root / "far.tum").string());
    std::string line;
    for (int k = 0; std::getline(in, line); ) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream ls(line);
      double t, x, y, z, qx, qy, qz, qw;
      ls >> t >> x >> y >> z >> qx >> qy >> qz >> qw;
      out.precision(17);
      out << t << " " << x + 100.0 * k++ << " " << y << " " << z << " " << qx << " " << qy << " " << qz << " " << qw << "\n";
    }
  }
  o.sequence_dir = (root / "seq").string();
  o.out_dir = (root / "out3").string();
  o.poses = (root / "far.tum").string();
  const Status s3 = RunEvalDepth(o, {});
  EXPECT_NE(s3.message().find("try a smaller --frames-per-reference"), std::string::npos) << s3.message();
  fs::remove_all(root);
}

}  // namespace
}  // namespace touchdown
