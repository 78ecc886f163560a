#include "daemon/commands/commands.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_campaign.h"

namespace touchdown {

int EvalCampaignCommand(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"worlds", true}, {"seed", true}, {"first", true}, {"out", true}, {"poses", true}, {"frames", true},
             {"dem", true}, {"max-redraws", true}, {"keep-sequences", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.positional().empty()) return UsageError("eval campaign takes no positional arguments");
  EvalCampaignOptions o;
  double seed = static_cast<double>(o.seed);
  if (!args.Int("worlds", &o.worlds) || !args.Num("seed", &seed) || !args.Int("first", &o.first) ||
      !args.Int("frames", &o.frames) || !args.Int("max-redraws", &o.max_redraws)) {
    return UsageError(args.error());
  }
  if (seed < 0 || seed != std::floor(seed) || seed > 4e9) return UsageError("--seed must be an integer in [0, 4e9]" + Got(seed));
  o.seed = static_cast<uint64_t>(seed);
  if (args.Has("out")) o.out_dir = args.Str("out");
  if (args.Has("poses")) o.poses = args.Str("poses");
  o.keep_sequences = args.Has("keep-sequences");
  // --dem may be given more than once: every occurrence, in order.
  for (int i = 3; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--dem") != 0) continue;
    auto dem = ParseCampaignDem(argv[++i]);
    if (!dem.ok()) return Fail(dem.status());
    o.dems.push_back(*dem);
  }
  if (const Status s = o.Validate(); !s.ok()) return UsageError(s.message());
  const auto bar = ProgressBar("eval campaign: worlds");
  const Status s = RunEvalCampaign(o, bar, [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s/campaign.json, worlds.csv, worst_sites.csv, reliability.png, slope_err_sigmas.png\n",
              o.out_dir.c_str());
  return 0;
}

}  // namespace touchdown
