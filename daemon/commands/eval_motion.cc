#include "daemon/commands/commands.h"

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_motion.h"
#include "daemon/mission/replay.h"
#include "daemon/options/pipeline_config.h"

namespace touchdown {

int EvalMotionCommand(int argc, char** argv) {
  Args args(argc, argv, 3, {{"method", true}, {"out", true}, {"window-frames", true}, {"anchor-sigma-m", true},
                            {"anchor-sigma-rad", true}, {"iterations", true}, {"sparse", false}, {"no-chain", false}, {"max-landmarks", true},
                            {"analytic-refine", false}, {"rho", true}, {"max-frames", true},
                            {"accel-sigma", true}, {"angular-accel-sigma", true}, {"gps-attitude-sigma-rad", true},
                            {"tracker-features", true}, {"derotate-min-deg", true}, {"no-templates", false}, {"anchors", false},
                            {"pixel-sigma", true},
                            {"iekf-features", true}, {"iekf-iterations", true}, {"iekf-accel-sigma", true},
                            {"iekf-angular-accel-sigma", true}, {"iekf-mount-sigma-rad", true}, {"iekf-seed-promotion", false},
                            {"iekf-reference-walk-m", true}, {"iekf-reference-walk-rad", true}, {"gps-position-sigma-m", true},
                            {"follow-s", true}, {"estimate-time-offset", false}, {"time-offset-sigma-s", true},
                            {"gps-bias-sigma-m", true}, {"gps-bias-tau-s", true}, {"no-imu", false}, {"gps-velocity-sigma-mps", true}, {"gps-velocity-bias-sigma-mps", true},
                            {"gps-attitude-walk-rad-per-sqrt-s", true}, {"gps-attitude-bias-sigma-rad", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("eval motion needs one SEQDIR");
  EvalMotionOptions o;
  o.sequence_dir = args.positional()[0];
  if (args.Has("out")) o.out_dir = args.Str("out");
  const std::string m = args.Has("method") ? args.Str("method") : "all";
  o.methods = m == "all" ? MotionMethods() : std::vector<std::string>{m};
  if (!args.Int("window-frames", &o.window.window_frames) || !args.Num("anchor-sigma-m", &o.window.anchor_position_sigma_m) ||
      !args.Num("anchor-sigma-rad", &o.window.anchor_rotation_sigma_rad) || !args.Int("iterations", &o.window.max_iterations) ||
      !args.Int("max-landmarks", &o.window.max_landmarks)) {
    return UsageError(args.error());
  }
  if (args.Has("sparse")) o.window.sparse_schur = true;
  if (args.Has("no-chain")) o.window.chain.enabled = false;
  if (args.Has("no-imu")) o.window.imu.enabled = false;
  if (args.Has("no-templates")) o.tracker.anchor_templates = false;
  if (args.Has("anchors")) o.window.marginalize = false;
  if (!args.Num("pixel-sigma", &o.window.pixel_sigma)) {
    return UsageError(args.error());
  }
  if (!args.Int("tracker-features", &o.tracker.max_features) || !args.Num("derotate-min-deg", &o.tracker.derotate_min_deg)) {
    return UsageError(args.error());
  }
  if (args.Has("analytic-refine")) o.analytic.refine = true;
  if (!args.Num("rho", &o.analytic.rho) || !args.Int("max-frames", &o.max_frames) ||
      !args.Num("accel-sigma", &o.window.accel_sigma) || !args.Num("angular-accel-sigma", &o.window.angular_accel_sigma) ||
      !args.Num("gps-attitude-sigma-rad", &o.window.gps_attitude_sigma_rad)) {
    return UsageError(args.error());
  }
  if (!args.Num("gps-position-sigma-m", &o.window.gps_position_sigma_m) || !args.Num("follow-s", &o.window.chain.follow_s)) {
    return UsageError(args.error());
  }
  if (args.Has("estimate-time-offset")) o.window.estimate_time_offset = true;
  if (!args.Num("time-offset-sigma-s", &o.window.time_offset_sigma_s) || !args.Num("gps-bias-sigma-m", &o.window.gps_bias_sigma_m) ||
      !args.Num("gps-bias-tau-s", &o.window.gps_bias_tau_s) || !args.Num("gps-velocity-sigma-mps", &o.window.gps_velocity_sigma_mps) ||
      !args.Num("gps-velocity-bias-sigma-mps", &o.window.gps_velocity_bias_sigma_mps) ||
      !args.Num("gps-attitude-walk-rad-per-sqrt-s", &o.window.gps_attitude_walk_rad_per_sqrt_s) ||
      !args.Num("gps-attitude-bias-sigma-rad", &o.window.gps_attitude_bias_sigma_rad)) {
    return UsageError(args.error());
  }
  if (!args.Int("iekf-features", &o.iekf.max_features) || !args.Int("iekf-iterations", &o.iekf.iterations) ||
      !args.Num("iekf-accel-sigma", &o.iekf.accel_sigma) || !args.Num("iekf-angular-accel-sigma", &o.iekf.angular_accel_sigma) ||
      !args.Num("iekf-mount-sigma-rad", &o.iekf.mount_rotation_sigma_rad)) {
    return UsageError(args.error());
  }
  if (!args.Num("iekf-reference-walk-m", &o.iekf.reference_walk_sigma_m) ||
      !args.Num("iekf-reference-walk-rad", &o.iekf.reference_walk_sigma_rad)) {
    return UsageError(args.error());
  }
  if (args.Has("iekf-seed-promotion")) o.iekf.promote_with_pose_uncertainty = false;
  const Status s = RunEvalMotion(o, ProgressBar("eval motion"));
  return s.ok() ? 0 : Fail(s);
}

}  // namespace touchdown
