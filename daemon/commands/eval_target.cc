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

int EvalTargetCommand(int argc, char** argv) {
  Args args(argc, argv, 3, {{"synthetic", true}, {"seed", true}, {"out", true}, {"world-views", true}, {"no-peer", false}, {"tau", true}, {"save-images", false}});
  if (!args.error().empty()) return UsageError(args.error());
  EvalTargetOptions o;
  int seed = 1;
  if (!args.Int("synthetic", &o.images) || !args.Int("seed", &seed) || !args.Int("world-views", &o.world_views) ||
      !args.Num("tau", &o.detector.tau)) {
    return UsageError(args.error());
  }
  if (seed < 0) return UsageError("--seed must be >= 0" + Got(seed));
  o.seed = static_cast<uint64_t>(seed);
  if (args.Has("out")) o.out_dir = args.Str("out");
  o.peer = !args.Has("no-peer");
  o.save_images = args.Has("save-images");
  const Status s = RunEvalTarget(o, ProgressBar("eval target"));
  return s.ok() ? 0 : Fail(s);
}

}  // namespace touchdown
