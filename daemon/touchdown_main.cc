// `touchdown`: the offline tool (DESIGN §12). Subcommands: render,
// contact-sheet. Exit status: 0 success, 1 failure (message on stderr),
// 2 bad command line.

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "daemon/calib_commands.h"
#include "daemon/detect_commands.h"
#include "daemon/link_commands.h"
#include "daemon/motion_commands.h"
#include "daemon/cli_args.h"
#include "daemon/eval_depth.h"
#include "daemon/eval_landing.h"
#include "daemon/world_config.h"
#include "modules/capture/sequence.h"
#include "sim/render_sequence.h"

namespace touchdown {
namespace {

int Render(int argc, char** argv) {
  Args args(argc, argv, 2,
            {{"world", true}, {"out", true}, {"frames", true}, {"seed", true}, {"dem", true}, {"ortho", true},
             {"lat", true}, {"lon", true}, {"altitude-agl", true}, {"speed", true}, {"width", true},
             {"height", true}, {"size-m", true}, {"no-depth", false}, {"threads", true}, {"overwrite", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.positional().empty()) return UsageError("render takes no positional arguments");
  if (!args.Has("world")) return UsageError("render needs --world WORLD.yaml");
  if (!args.Has("out")) return UsageError("render needs --out DIR");
  auto job_or = LoadRenderJob(args.Str("world"));
  if (!job_or.ok()) return Fail(job_or.status());
  sim::RenderJob job = std::move(*job_or);
  double seed = static_cast<double>(job.world.seed), size = 0;
  int width = job.camera.width(), height = job.camera.height();
  if (!args.Int("frames", &job.frames) || !args.Num("seed", &seed) || !args.Num("lat", &job.world.origin.lat_deg) ||
      !args.Num("lon", &job.world.origin.lon_deg) || !args.Num("altitude-agl", &job.flight.altitude_agl_m) ||
      !args.Num("speed", &job.flight.speed_mps) || !args.Int("width", &width) || !args.Int("height", &height) ||
      !args.Num("size-m", &size) || !args.Int("threads", &job.world.threads)) {
    return UsageError(args.error());
  }
  if (args.Has("lat") != args.Has("lon")) return UsageError("--lat and --lon go together");
  if (seed < 0 || seed != std::floor(seed)) return UsageError("--seed must be a non-negative integer");
  job.world.seed = static_cast<uint64_t>(seed);
  if (args.Has("dem")) job.world.dem_path = args.Str("dem");
  if (args.Has("ortho")) job.world.appearance.ortho_path = args.Str("ortho");
  if (args.Has("size-m")) job.world.size_east_m = job.world.size_north_m = size;
  if (args.Has("no-depth")) job.write_depth = false;
  if (args.Has("width") || args.Has("height")) {
    if (width <= 0 || height <= 0 || width > 16384 || height > 16384) return UsageError("--width/--height must be in [1, 16384]");
    const double hfov = 2 * std::atan(0.5 * job.camera.width() / job.camera.fx()) * 180 / M_PI;
    job.camera = PinholeCamera::FromHorizontalFov(width, height, hfov, job.camera.distortion());
  }
  job.image.threads = job.world.threads;
  if (job.world.dem_path.empty() && args.Str("world").find("dem") != std::string::npos && !args.Has("dem")) {
    // dem-example.yaml ships without a DEM: say what is missing.
    return UsageError("this world needs a DEM: pass --dem PATH (e.g. ../shared/data/dem/n00_e006_3arc_v2.dt1)");
  }
  job.world_yaml = RenderJobToYaml(job);
  std::cerr << "touchdown render: " << job.frames << " frames " << job.camera.width() << "x" << job.camera.height()
            << ", " << sim::PatternName(job.flight.pattern) << " at " << job.flight.altitude_agl_m << " m AGL, world "
            << job.world.size_east_m << " x " << job.world.size_north_m << " m ("
            << (job.world.dem_path.empty() ? "procedural" : job.world.dem_path) << ")\n";
  auto summary = sim::RenderSequence(job, args.Str("out"), args.Has("overwrite"), ProgressBar("render"),
                                     [](const std::string& s) { std::cerr << "building world: " << s << "\n"; });
  if (!summary.ok()) return Fail(summary.status());
  std::printf("wrote %s: %d frames (world %.1f s, render %.1f ms/frame, write %.1f s; AGL %.1f-%.1f m)\n",
              args.Str("out").c_str(), summary->frames, summary->build_s, 1000 * summary->render_s / summary->frames,
              summary->write_s, summary->min_agl_m, summary->max_agl_m);
  return 0;
}

int ContactSheet(int argc, char** argv) {
  Args args(argc, argv, 2, {{"out", true}, {"count", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("contact-sheet needs exactly one SEQDIR");
  if (!args.Has("out")) return UsageError("contact-sheet needs --out PNG");
  int count = 6;
  if (!args.Int("count", &count)) return UsageError(args.error());
  if (count < 1 || count > 64) return UsageError("--count must be in [1, 64]");
  auto seq = SequenceReader::Open(args.positional()[0]);
  if (!seq.ok()) return Fail(seq.status());
  const int n = std::min<int>(count, seq->frames().size());
  const int tile_w = 320, tile_h = tile_w * seq->camera().camera.height() / seq->camera().camera.width();
  cv::Mat sheet(n * tile_h, 2 * tile_w, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int k = 0; k < n; ++k) {
    const size_t idx = n == 1 ? 0 : static_cast<size_t>(k) * (seq->frames().size() - 1) / (n - 1);
    auto frame = seq->ReadFrame(idx);
    if (!frame.ok()) return Fail(frame.status());
    cv::Mat img8 = frame->image, tile, colour;
    if (img8.depth() == CV_16U) img8.convertTo(img8, CV_8U, 1.0 / 257);
    cv::resize(img8, tile, {tile_w, tile_h}, 0, 0, cv::INTER_AREA);
    cv::cvtColor(tile, colour, cv::COLOR_GRAY2BGR);
    colour.copyTo(sheet(cv::Rect(0, k * tile_h, tile_w, tile_h)));
    cv::putText(sheet, "frame " + std::to_string(seq->frames()[idx].index), {8, k * tile_h + 20},
                cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 255, 255}, 1);
    if (seq->has_truth()) {
      auto depth = seq->ReadTruthDepth(idx);
      if (depth.ok()) {
        double lo, hi;
        cv::Mat valid = *depth == *depth;  // not NaN
        cv::minMaxLoc(*depth, &lo, &hi, nullptr, nullptr, valid);
        cv::Mat d8, dcol, dt;
        depth->convertTo(d8, CV_8U, 255.0 / std::max(hi - lo, 1e-6), -255.0 * lo / std::max(hi - lo, 1e-6));
        cv::applyColorMap(d8, dcol, cv::COLORMAP_TURBO);
        dcol.setTo(cv::Scalar(0, 0, 0), ~valid);
        cv::resize(dcol, dt, {tile_w, tile_h}, 0, 0, cv::INTER_AREA);
        dt.copyTo(sheet(cv::Rect(tile_w, k * tile_h, tile_w, tile_h)));
        char label[96];
        std::snprintf(label, sizeof(label), "depth %.1f-%.1f m", lo, hi);
        cv::putText(sheet, label, {tile_w + 8, k * tile_h + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1);
      }
    }
  }
  if (!cv::imwrite(args.Str("out"), sheet)) return Fail(Status::Error(args.Str("out") + ": cannot write PNG"));
  std::printf("wrote %s (%d frames)\n", args.Str("out").c_str(), n);
  return 0;
}

int EvalDepth(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"out", true}, {"frames-per-reference", true}, {"reference-stride", true}, {"poses", true},
             {"sgbm-baseline-m", true}, {"max-references", true}, {"threads", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("eval depth needs exactly one SEQDIR");
  EvalDepthOptions o;
  o.sequence_dir = args.positional()[0];
  if (args.Has("out")) o.out_dir = args.Str("out");
  if (args.Has("poses")) o.poses = args.Str("poses");
  if (!args.Int("frames-per-reference", &o.frames_per_reference) || !args.Int("reference-stride", &o.reference_stride) ||
      !args.Num("sgbm-baseline-m", &o.sgbm_baseline_m) || !args.Int("max-references", &o.max_references) ||
      !args.Int("threads", &o.parallax.threads)) {
    return UsageError(args.error());
  }
  const Status s = RunEvalDepth(o, ProgressBar("eval depth: references"));
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s/report.json\n", o.out_dir.c_str());
  return 0;
}

int EvalLanding(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"out", true}, {"poses", true}, {"points", true}, {"frames-per-reference", true}, {"reference-stride", true},
             {"slope-margin-sigmas", true}, {"error-correlation-m", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("eval landing needs exactly one SEQDIR");
  EvalLandingOptions o;
  o.sequence_dir = args.positional()[0];
  if (args.Has("out")) o.out_dir = args.Str("out");
  if (args.Has("poses")) o.poses = args.Str("poses");
  if (args.Has("points")) o.points = args.Str("points");
  if (!args.Int("frames-per-reference", &o.frames_per_reference) || !args.Int("reference-stride", &o.reference_stride) ||
      !args.Num("slope-margin-sigmas", &o.landing.slope_margin_sigmas) ||
      !args.Num("error-correlation-m", &o.landing.error_correlation_m)) {
    return UsageError(args.error());
  }
  // --points truth draws every point's noise independently: no correlation to allow for.
  if (o.points == "truth" && !args.Has("error-correlation-m")) o.landing.error_correlation_m = 0;
  const Status s = RunEvalLanding(o, ProgressBar("eval landing: frames"));
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s/report.json, candidates.json, map.tif, map.png, map.tdmap\n", o.out_dir.c_str());
  return 0;
}

int Export(int argc, char** argv) {
  Args args(argc, argv, 2, {{"geotiff", true}, {"png", true}, {"ply", true}, {"resolution", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1 || !args.Has("geotiff")) return UsageError("export needs MAP.tdmap --geotiff OUT.tif");
  ExportCommandOptions o;
  o.snapshot = args.positional()[0];
  o.geotiff = args.Str("geotiff");
  o.png = args.Str("png");
  o.ply = args.Str("ply");
  if (!args.Num("resolution", &o.resolution_m)) return UsageError(args.error());
  const Status s = RunExport(o);
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s\n", o.geotiff.c_str());
  return 0;
}

int Eval(int argc, char** argv) {
  if (argc < 3) return UsageError("eval needs a kind: depth | landing | target | motion");
  const std::string kind = argv[2];
  if (kind == "depth") return EvalDepth(argc, argv);
  if (kind == "landing") return EvalLanding(argc, argv);
  if (kind == "target") return EvalTargetCommand(argc, argv);
  if (kind == "motion") return EvalMotionCommand(argc, argv);
  return UsageError("unknown eval kind '" + kind + "'");
}

}  // namespace
}  // namespace touchdown

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "help")) {
    std::cout << touchdown::kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "render") return touchdown::Render(argc, argv);
    if (cmd == "contact-sheet") return touchdown::ContactSheet(argc, argv);
    if (cmd == "eval") return touchdown::Eval(argc, argv);
    if (cmd == "export") return touchdown::Export(argc, argv);
    if (cmd == "replay") return touchdown::ReplayCommand(argc, argv);
    if (cmd == "calib") return touchdown::CalibCommand(argc, argv);
    if (cmd == "render-calib") return touchdown::RenderCalibCommand(argc, argv);
    if (cmd == "detect") return touchdown::DetectCommand(argc, argv);
    if (cmd == "planner") return touchdown::PlannerCommand(argc, argv);
    if (cmd == "flightsim") return touchdown::FlightSimCommand(argc, argv);
    if (cmd == "pty-bridge") return touchdown::PtyBridgeCommand(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "touchdown: " << cmd << ": " << e.what() << "\n";
    return 1;
  }
  return touchdown::UsageError("unknown command '" + cmd + "'");
}
