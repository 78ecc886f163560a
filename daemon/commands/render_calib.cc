#include "daemon/commands/commands.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <yaml-cpp/yaml.h>

#include "daemon/commands/cli_args.h"
#include "calib/chessboard_calibration.h"
#include "modules/capture/sequence.h"
#include "sim/calib_scene.h"

namespace touchdown {

int RenderCalibCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"out", true}, {"seed", true}, {"views", true}, {"noise", true}, {"translating", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.Has("out")) return UsageError("render-calib needs --out DIR");
  sim::CalibSessionOptions o;
  double seed = 1;
  if (!args.Num("seed", &seed) || !args.Int("views", &o.rotation_views) || !args.Num("noise", &o.image_noise_sigma)) {
    return UsageError(args.error());
  }
  o.seed = static_cast<uint64_t>(std::max(0.0, seed));
  o.translating = args.Has("translating");
  auto t = sim::WriteCalibSession(o, args.Str("out"));
  if (!t.ok()) return Fail(t.status());
  std::printf("wrote %s: intrinsics/ (%d views), rotation/ (%d views + gpsins.csv%s), gpsins_a.csv, gpsins_b.csv, truth.yaml\n",
              args.Str("out").c_str(), o.intrinsics_views, o.rotation_views,
              o.translating ? "; the camera translating over a flat board" : "; the rig rotating about the camera");
  return 0;
}

}  // namespace touchdown
