#pragma once
// `touchdown replay` (issue 8): a recorded sequence through the whole
// pipeline as fast as it runs, with the map, candidates, poses and a report;
// against truth/ when the sequence has it.

#include <atomic>
#include <functional>
#include <memory>
#include <string>

#include "daemon/pipeline/pipeline.h"
#include "daemon/pipeline/sequence_source.h"
#include "modules/capture/sequence.h"
#include "modules/common/status.h"

namespace touchdown {

struct ReplayOptions {
  std::string sequence_dir;
  std::string out_dir;
  PipelineOptions pipeline;
  // touchdownd: map snapshots in `state_dir` (STATE/map.tdmap, loaded at start
  // when present — after a crash the run continues from the last one — and
  // saved every `snapshot_interval_s` and at the end); `stop` ends the run
  // early (SIGINT/SIGTERM), the outputs are still written.
  std::string state_dir;
  double snapshot_interval_s = 30;
  std::string on_corrupt = "quarantine";  // a snapshot that cannot be loaded: quarantine | refuse (mission_support.h)
  const std::atomic<bool>* stop = nullptr;
  Status Validate() const;
};

// Writes OUT/map.tif, map.png, map.tdmap, candidates.json, poses.tum, report.json.
Status RunReplay(const ReplayOptions& options, const std::function<void(int, int)>& progress);

}  // namespace touchdown
