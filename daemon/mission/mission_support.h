#pragma once
// What touchdownd's live modes (sim, flight) share: the map's candidates as
// the planner's candidate source, the monitor's view of a running pipeline
// and planner, the stage statistics as JSON, and the end-of-run outputs.

#include <atomic>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "daemon/monitor/monitor.h"
#include "daemon/pipeline/pipeline.h"
#include "daemon/pipeline/planner_stage.h"
#include "daemon/mission/report.h"
#include "modules/common/geodesy.h"
#include "planner/planner.h"

namespace touchdown {

// The map's landing candidates for the planner (same world frame), best
// first; all of them, so a site that drops out counts as rejected by vision.
// The planner's thread never waits for the map: while the mapping thread
// holds it (a batch insert, a rescore of every site), the last list read
// stands in. The vehicle link is serviced on the planner's thread, and an
// autopilot drops out of offboard after ~1 s without setpoints.
class MapCandidates final : public planner::CandidateSource {
 public:
  explicit MapCandidates(const Pipeline& p) : p_(p) {}
  std::vector<planner::Candidate> Candidates() const override;
  uint64_t reads_deferred() const { return deferred_.load(); }

 private:
  const Pipeline& p_;
  mutable std::mutex last_mutex_;  // callers on several threads (the planner, the mission loop's hooks)
  mutable std::vector<planner::Candidate> last_;
  mutable std::atomic<uint64_t> deferred_{0};
};

// "stages": {name: {items, ms, drops, errors, max_ms, max_queue}, ...} as a key of an open object.
// "alignment": the batch-to-map counters (map/batch_alignment.h).
void WriteAlignment(Json& j, const map::AlignmentCounters& a);
// "stages" (per stage: items, ms, drops, errors, max_ms, max_queue, last_error) and "alignment".
void WriteStageStats(Json& j, const Pipeline& pipeline);

// A snapshot that cannot be loaded at start (corrupt, truncated, from
// another build) under policy "quarantine" is renamed to
// PATH.corrupt-YYYYMMDDTHHMMSSZ and logged at ERROR; the run starts with an
// empty map (in flight, a damaged cache must not keep vision and the
// planner down). Returns the new name. Under "refuse" (or if the rename
// fails) the load error itself, with `context`.
StatusOr<std::string> QuarantineSnapshot(const std::string& path, const std::string& policy, const Status& load_error,
                                         const std::string& context);
// state.on_corrupt values: "quarantine" | "refuse".
Status ValidateOnCorrupt(const std::string& policy);

// Returns the allocator's free pages to the system (glibc malloc_trim). The
// live modes call it after each periodic snapshot: large transient buffers
// (snapshots, rasters) otherwise leave the heap's resident size stepped up
// for hours (make soak measures it).
void ReleaseFreeMemory();

// This process's resident set size in MiB (/proc/self/statm; NaN if unreadable).
double ResidentMegabytes();

// The monitor's camera view: the frame (at most 640 wide) with its tracked features circled, as JPEG.
std::vector<uint8_t> CameraViewJpeg(const Pipeline::CameraView& view);

// The monitor's provider for a running mission: /api/status is an object with
// `mode`, `phase`, the keys `vehicle` writes, `frames`, `candidates`,
// `blocks` and the stage statistics; /api/candidates and /map.png from the
// map (rasterised at most every 2 s); operator actions into the planner.
MonitorProvider MissionMonitor(const std::string& mode, Pipeline& pipeline, PlannerStage& stage, const LocalFrame& world,
                               std::function<void(Json&)> vehicle, std::function<int()> frames);

// Starts the monitor (nullptr and a log line when it cannot bind: the
// mission runs on without it).
std::unique_ptr<Monitor> StartMonitor(const std::string& who, const MonitorOptions& options, MonitorProvider provider,
                                      const std::function<void(int)>& started);

// OUT/map.tif, OUT/map.png (with `track` and `mark`), OUT/candidates.json and
// OUT/poses.tum from the pipeline's final state.
Status WriteMissionOutputs(const std::string& out_dir, const Pipeline& pipeline, const LocalFrame& world,
                           const std::vector<Eigen::Vector2d>& track, const std::optional<Eigen::Vector2d>& mark);

}  // namespace touchdown
