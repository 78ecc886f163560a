#pragma once
// What every live mission (sim, flight) does around its own set-up, in one
// place: the planner's log, the planner and vision threads, the monitor, the
// 20 ms watch loop with periodic map snapshots, the ordered shutdown
// (monitor, source, pipeline, planner), and the report keys both write.

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "daemon/mission/mission_support.h"
#include "daemon/mission/report.h"
#include "daemon/monitor/monitor.h"
#include "daemon/pipeline/pipeline.h"
#include "daemon/pipeline/planner_stage.h"

namespace touchdown {

class MissionRunner {
 public:
  // `mode` names the mission in log lines and the monitor ("sim", "flight").
  MissionRunner(std::string mode, PlannerStage& stage);
  ~MissionRunner();  // stops whatever still runs
  MissionRunner(const MissionRunner&) = delete;
  MissionRunner& operator=(const MissionRunner&) = delete;

  // Keeps the planner's log lines for the report and logs each. Before stage.Open().
  void CapturePlannerLog();
  void StartPlanner();
  void StartVision(Pipeline& pipeline, FrameSource& source);
  void StartMonitor(const MonitorOptions& options, const LocalFrame& world, std::function<void(Json&)> vehicle,
                    std::function<int()> frames, const std::function<void(int)>& started);

  struct LoopOptions {
    std::string snapshot_path;          // the map snapshot, saved every snapshot_interval_s
    double snapshot_interval_s = 30;
    std::function<double()> now;        // the mission's clock [s] (simulated or real)
    const std::atomic<bool>* stop = nullptr;  // SIGINT/SIGTERM
  };
  // Every 20 ms: a snapshot when due, then `tick(now)`; returns the end
  // reason `tick` gives, or "stopped" when *stop is set.
  std::string Loop(const LoopOptions& options, const std::function<std::optional<std::string>(double now)>& tick);

  // Ordered shutdown: the monitor, then `source_done` set and the pipeline
  // stopped and joined, then the planner. Returns the pipeline's status.
  // Once: later calls (and the destructor) only return it.
  Status Stop(std::atomic<bool>& source_done);

  // The keys both reports write: final_phase, candidates, blocks,
  // waypoints_sent, envelope_blocked, stages, planner_log.
  void WriteCommonReport(Json& j) const;

 private:
  std::string mode_;
  PlannerStage& stage_;
  Pipeline* pipeline_ = nullptr;
  std::unique_ptr<Monitor> monitor_;
  std::atomic<bool> planner_stop_{false};
  std::thread planning_, vision_;
  Status pipeline_status_ = Status::Ok();
  bool stopped_ = false;
  mutable std::mutex log_mutex_;
  std::vector<std::string> log_;
};

}  // namespace touchdown
