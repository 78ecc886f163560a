#include "daemon/commands/commands.h"

#include <cstdio>
#include <sstream>
#include <string>

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_altitude.h"

namespace touchdown {

int EvalAltitudeCommand(int argc, char** argv) {
  Args args(argc, argv, 3,
            {{"world", true}, {"altitudes", true}, {"poses", true}, {"out", true}, {"dem", true}, {"speed", true},
             {"fps", true}, {"span-fraction", true}, {"span-s", true}, {"references", true}, {"min-track-m", true}, {"terrain-resolution-m", true},
             {"max-frames-per-reference", true}, {"sgbm-baseline-m", true}, {"keep-sequences", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.positional().empty()) return UsageError("eval altitude-sweep takes no positional arguments");
  EvalAltitudeOptions o;
  o.world_yaml = args.Str("world");
  if (!args.Num("speed", &o.speed_mps) || !args.Num("fps", &o.frame_rate_hz) || !args.Num("span-fraction", &o.span_fraction) ||
      !args.Num("span-s", &o.span_s) || !args.Int("references", &o.references) || !args.Num("min-track-m", &o.min_track_m) || !args.Num("terrain-resolution-m", &o.terrain_resolution_m) ||
      !args.Int("max-frames-per-reference", &o.max_frames_per_reference) || !args.Num("sgbm-baseline-m", &o.sgbm_baseline_m)) {
    return UsageError(args.error());
  }
  if (args.Has("span-fraction") && args.Has("span-s")) return UsageError("--span-fraction and --span-s exclude each other");
  if (args.Has("altitudes")) {
    o.altitudes_m.clear();
    std::stringstream list(args.Str("altitudes"));
    std::string item;
    while (std::getline(list, item, ',')) {
      size_t used = 0;
      double a = 0;
      try {
        a = std::stod(item, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != item.size()) return UsageError("--altitudes must be a comma-separated list of metres, got '" + item + "'");
      o.altitudes_m.push_back(a);
    }
  }
  if (args.Has("poses")) o.poses = args.Str("poses");
  if (args.Has("out")) o.out_dir = args.Str("out");
  if (args.Has("dem")) o.dem_path = args.Str("dem");
  o.keep_sequences = args.Has("keep-sequences");
  if (const Status s = o.Validate(); !s.ok()) return UsageError(s.message());
  const Status s = RunEvalAltitudeSweep(o, ProgressBar("eval altitude-sweep"),
                                        [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s/altitude_sweep.json, altitude_sweep.csv, altitude_sweep.md, error_vs_range.png\n", o.out_dir.c_str());
  return 0;
}

}  // namespace touchdown
