#pragma once
// `touchdown eval motion` (issue 5): motion stamps of a sequence by each
// method, against the truth poses when the sequence has them.

#include <functional>
#include <string>
#include <vector>

#include "modules/common/status.h"
#include "modules/stamping/analytic.h"
#include "modules/stamping/iekf.h"
#include "modules/stamping/window_ba.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown {

struct EvalMotionOptions {
  std::string sequence_dir;
  std::string out_dir = "eval-motion";
  std::vector<std::string> methods = {"gpsins", "iekf", "analytic", "window", "offline"};
  int max_frames = 0;  // evaluate only the first N frames (0 = all)
  tracking::TrackerOptions tracker;
  stamping::WindowOptions window;
  stamping::AnalyticOptions analytic;
  stamping::IekfOptions iekf;
  Status Validate() const;
};

// Every method, in the order they run.
const std::vector<std::string>& MotionMethods();

Status RunEvalMotion(const EvalMotionOptions& options, const std::function<void(int, int)>& progress);

}  // namespace touchdown
