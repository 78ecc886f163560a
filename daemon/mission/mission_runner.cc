#include "daemon/mission/mission_runner.h"

#include <chrono>

#include <glog/logging.h>

namespace touchdown {

MissionRunner::MissionRunner(std::string mode, PlannerStage& stage) : mode_(std::move(mode)), stage_(stage) {}

MissionRunner::~MissionRunner() {
  std::atomic<bool> done{true};
  (void)Stop(done);  // only when the mission returned early
}

void MissionRunner::CapturePlannerLog() {
  stage_.SetLogger([this](const std::string& s) {
    std::lock_guard lock(log_mutex_);
    log_.push_back(s);
    LOG(INFO) << "planner: " << s;
  });
}

void MissionRunner::StartPlanner() {
  planning_ = std::thread([this] { stage_.Run(planner_stop_); });
}

void MissionRunner::StartVision(Pipeline& pipeline, FrameSource& source) {
  pipeline_ = &pipeline;
  vision_ = std::thread([this, &pipeline, &source] { pipeline_status_ = pipeline.Run(source); });
}

void MissionRunner::StartMonitor(const MonitorOptions& options, const LocalFrame& world, std::function<void(Json&)> vehicle,
                                 std::function<int()> frames, const std::function<void(int)>& started) {
  monitor_ = touchdown::StartMonitor(mode_, options,
                                     MissionMonitor(mode_, *pipeline_, stage_, world, std::move(vehicle), std::move(frames)), started);
}

std::string MissionRunner::Loop(const LoopOptions& o, const std::function<std::optional<std::string>(double)>& tick) {
  double next_snapshot = o.now() + o.snapshot_interval_s;
  while (true) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const double now = o.now();
    if (pipeline_ && now >= next_snapshot) {
      if (const Status s = pipeline_->SaveMap(o.snapshot_path); !s.ok()) LOG(WARNING) << mode_ << ": snapshot failed: " << s.message();
      ReleaseFreeMemory();
      next_snapshot = now + o.snapshot_interval_s;
    }
    if (const auto end = tick(now)) return *end;
    if (o.stop && o.stop->load()) return "stopped";
  }
}

Status MissionRunner::Stop(std::atomic<bool>& source_done) {
  if (stopped_) return pipeline_status_;
  stopped_ = true;
  if (monitor_) monitor_->Stop();
  monitor_.reset();
  source_done.store(true);
  if (pipeline_) pipeline_->Stop();
  if (vision_.joinable()) vision_.join();
  planner_stop_.store(true);
  if (planning_.joinable()) planning_.join();
  return pipeline_status_;
}

void MissionRunner::WriteCommonReport(Json& j) const {
  j.Key("final_phase").Value(planner::PhaseName(stage_.phase()));
  if (pipeline_) {
    std::lock_guard lock(pipeline_->map_mutex());
    j.Key("candidates").Value(static_cast<int>(pipeline_->scorer().candidate_count()));
    j.Key("blocks").Value(static_cast<int>(pipeline_->elevation_map().block_count()));
  }
  const auto& pc = stage_.counters();
  j.Key("waypoints_sent").Value(static_cast<double>(pc.waypoints_sent));
  j.Key("envelope_blocked").Value(static_cast<double>(pc.envelope_blocked));
  // The vehicle link's health (after the planner thread has stopped): the wire decoder, and the MAVLink adapter's view.
  const auto d = stage_.link().decoder_counters();
  auto n = [](uint64_t v) { return static_cast<double>(v); };
  j.Key("vehicle_link").BeginObject().Key("protocol").Value(std::string(stage_.mavlink() ? "mavlink" : "touchdown"));
  j.Key("frames_ok").Value(n(d.frames_ok)).Key("garbage_bytes").Value(n(d.garbage_bytes)).Key("bad_crc").Value(n(d.bad_crc));
  j.Key("bad_length").Value(n(d.bad_length)).Key("bad_checksum").Value(n(d.bad_checksum)).Key("bad_value").Value(n(d.bad_value));
  j.Key("reopens").Value(n(stage_.link().opens() > 0 ? stage_.link().opens() - 1 : 0));
  if (const auto* m = stage_.mavlink()) {
    const auto& a = m->counters();
    const auto& mc = m->mavlink_counters();
    j.Key("heartbeats_in").Value(n(a.heartbeats_in)).Key("states_out").Value(n(a.states_out)).Key("states_gated").Value(n(a.states_gated));
    j.Key("setpoints_sent").Value(n(a.setpoints_sent)).Key("mode_requests").Value(n(a.mode_requests));
    j.Key("commands_sent").Value(n(a.commands_sent)).Key("commands_acked").Value(n(a.commands_acked));
    j.Key("commands_refused").Value(n(a.commands_refused)).Key("commands_unanswered").Value(n(a.commands_unanswered));
    j.Key("landing_targets_sent").Value(n(a.landing_targets_sent)).Key("frames_lost").Value(n(mc.frames_lost));
    j.Key("bad_signature").Value(n(mc.bad_signature)).Key("unsigned_refused").Value(n(mc.unsigned_refused));
    j.Key("pilot_override").Value(m->status().pilot_override).Key("max_setpoint_gap_s").Value(a.max_setpoint_gap_s);
  }
  j.EndObject();
  if (pipeline_) WriteStageStats(j, *pipeline_);
  j.Key("planner_log").BeginArray();
  {
    std::lock_guard lock(log_mutex_);
    for (const auto& l : log_) j.Value(l);
  }
  j.EndArray();
}

}  // namespace touchdown
