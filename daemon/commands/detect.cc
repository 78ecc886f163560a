#include "daemon/commands/commands.h"

#include <cstdio>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_target.h"
#include "daemon/mission/report.h"
#include "modules/detection/target_detector.h"

namespace touchdown {
namespace {
bool ParseRange(const std::string& s, double* lo, double* hi) {
  std::istringstream in(s);
  char colon = 0;
  if (!(in >> *lo >> colon >> *hi) || colon != ':') return false;
  in >> std::ws;
  return in.eof();
}

}  // namespace

int DetectCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"square-px", true}, {"json", false}, {"tau", true}, {"board", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().empty()) return UsageError("detect needs at least one IMAGE");
  detection::DetectorOptions o;
  if (args.Has("square-px") && !ParseRange(args.Str("square-px"), &o.min_square_px, &o.max_square_px)) {
    return UsageError("--square-px must be MIN:MAX, got '" + args.Str("square-px") + "'");
  }
  if (!args.Num("tau", &o.tau)) return UsageError(args.error());
  if (args.Has("board")) {
    int nx = 0, ny = 0;
    if (std::sscanf(args.Str("board").c_str(), "%dx%d", &nx, &ny) != 2) return UsageError("--board must be NxM squares, e.g. 6x6");
    o.target.squares_x = nx;
    o.target.squares_y = ny;
  }
  if (const Status s = o.Validate(); !s.ok()) return Fail(s);
  const detection::TargetDetector detector(o);
  const bool json = args.Has("json");
  int failures = 0;
  for (const std::string& path : args.positional()) {
    // Colour files are read as grey; 16-bit files keep their depth.
    const cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE | cv::IMREAD_ANYDEPTH);
    StatusOr<detection::Detection> d = img.empty() ? StatusOr<detection::Detection>(Status::Error("cannot read image"))
                                                   : detector.Detect(img);
    if (!d.ok()) {
      ++failures;
      if (json) {
        Json j;
        j.BeginObject().Key("image").Value(path).Key("error").Value(d.status().message()).EndObject();
        std::cout << j.str() << "\n";
      } else {
        std::cout << path << ": error: " << d.status().message() << "\n";
      }
      continue;
    }
    if (json) {
      Json j;
      j.BeginObject().Key("image").Value(path).Key("found").Value(d->found);
      j.Key("x_px").Value(d->found ? d->px.x() : NAN).Key("y_px").Value(d->found ? d->px.y() : NAN);
      j.Key("quality").Value(d->quality).Key("inliers").Value(d->inliers).Key("score").Value(d->score).EndObject();
      std::cout << j.str() << "\n";
    } else if (d->found) {
      std::printf("%s: found at (%.1f, %.1f) px, quality %.3f, %d inliers, score %.2f\n", path.c_str(), d->px.x(), d->px.y(),
                  d->quality, d->inliers, d->score);
    } else {
      std::printf("%s: not found (best score %.2f < tau %.2f)\n", path.c_str(), d->score, o.tau);
    }
  }
  return failures ? 1 : 0;
}

}  // namespace touchdown
