#pragma once
// `touchdown eval target` (issue 6): ROC of the landing-target detector on
// rendered terrain with synthetic targets pasted into half the images, beside
// OpenCV's findChessboardCornersSB on the same images, plus the world
// location error of detections of the world's own target located with the
// truth depth.

#include <functional>
#include <string>

#include "modules/common/status.h"
#include "modules/detection/target_detector.h"

namespace touchdown {

struct EvalTargetOptions {
  int images = 400;             // half with a target
  uint64_t seed = 1;
  std::string out_dir = "eval-target";
  int width = 640, height = 480;
  double hfov_deg = 60;
  int world_views = 12;         // views of the world's own target for the location error
  bool peer = true;             // run findChessboardCornersSB
  bool save_images = false;     // every image as DIR/sample_K_{target,none}.png (else the first 4)
  detection::DetectorOptions detector;
  Status Validate() const;
};

Status RunEvalTarget(const EvalTargetOptions& options, const std::function<void(int, int)>& progress);

}  // namespace touchdown
