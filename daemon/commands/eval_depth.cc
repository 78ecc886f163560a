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

int EvalDepthCommand(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"out", true}, {"frames-per-reference", true}, {"reference-stride", true}, {"poses", true},
             {"sgbm-baseline-m", true}, {"max-references", true}, {"threads", true}, {"no-peers", false}});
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
  o.peers = !args.Has("no-peers");
  const Status s = RunEvalDepth(o, ProgressBar("eval depth: references"));
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s/report.json\n", o.out_dir.c_str());
  return 0;
}

}  // namespace touchdown
