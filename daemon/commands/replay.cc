#include "daemon/commands/commands.h"

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_motion.h"
#include "daemon/mission/replay.h"
#include "daemon/options/pipeline_config.h"

namespace touchdown {

int ReplayCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"out", true}, {"poses", true}, {"config", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("replay needs one SEQDIR");
  if (!args.Has("out")) return UsageError("replay needs --out DIR");
  ReplayOptions o;
  o.sequence_dir = args.positional()[0];
  o.out_dir = args.Str("out");
  if (args.Has("config")) {
    auto c = LoadPipelineConfig(args.Str("config"), o.pipeline);
    if (!c.ok()) return Fail(c.status());
    o.pipeline = *c;
  }
  if (args.Has("poses")) o.pipeline.poses = args.Str("poses");
  const Status s = RunReplay(o, ProgressBar("replay"));
  return s.ok() ? 0 : Fail(s);
}

}  // namespace touchdown
