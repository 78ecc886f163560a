#include "daemon/commands/commands.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <unistd.h>
#include <vector>

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_depth.h"
#include "daemon/eval/eval_landing.h"
#include "daemon/options/world_config.h"
#include "modules/capture/sequence.h"
#include "sim/render_sequence.h"

namespace touchdown {

int EvalLandingCommand(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"out", true}, {"poses", true}, {"points", true}, {"frames-per-reference", true}, {"reference-stride", true},
             {"slope-margin-sigmas", true}, {"obstacle-margin-sigmas", true}, {"error-correlation-m", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("eval landing needs exactly one SEQDIR");
  EvalLandingOptions o;
  o.sequence_dir = args.positional()[0];
  if (args.Has("out")) o.out_dir = args.Str("out");
  if (args.Has("poses")) o.poses = args.Str("poses");
  if (args.Has("points")) o.points = args.Str("points");
  if (!args.Int("frames-per-reference", &o.frames_per_reference) || !args.Int("reference-stride", &o.reference_stride) ||
      !args.Num("slope-margin-sigmas", &o.landing.slope_margin_sigmas) ||
      !args.Num("obstacle-margin-sigmas", &o.landing.obstacle_margin_sigmas) ||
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

}  // namespace touchdown
