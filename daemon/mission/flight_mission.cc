#include "daemon/mission/flight_mission.h"

#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <thread>

#include <glog/logging.h>

#include "daemon/mission/mission_runner.h"
#include "daemon/mission/mission_support.h"
#include "daemon/mission/report.h"
#include "daemon/pipeline/live_camera.h"
#include "map/snapshot.h"
#include "modules/capture/recorder.h"
#include "modules/capture/sequence.h"
#include "modules/common/files.h"

namespace touchdown {
namespace fs = std::filesystem;

Status FlightOptions::Validate() const {
  if (intrinsics_yaml.empty()) return Status::Error("capture.intrinsics: the camera's camera.yaml (sequence format) is needed");
  auto intr = ReadCameraYaml(intrinsics_yaml);
  if (!intr.ok()) return intr.status().WithContext("capture.intrinsics");
  capture::CameraOptions c = camera;
  c.width = intr->camera.width();
  c.height = intr->camera.height();
  TD_RETURN_IF_ERROR(c.Validate());
  if (!capture::CameraBackendBuilt(c.backend)) {
    return Status::Error("camera backend " + c.backend + ": this build has none (install the -dev package, see README, and rebuild)");
  }
  if (!(camera_latency_s >= 0 && camera_latency_s <= 1)) return Status::Error("capture.latency_s must be in [0, 1]" + Got(camera_latency_s));
  if (origin) TD_RETURN_IF_ERROR(ValidateGeodetic(*origin, "capture.origin"));
  if (state_dir.empty()) return Status::Error("state.dir must not be empty");
  if (out_dir.empty()) return Status::Error("output.dir must not be empty");
  TD_RETURN_IF_ERROR(InRange("state.snapshot_interval_s", snapshot_interval_s, 0, 86400));
  if (!(max_run_s >= 0) || !std::isfinite(max_run_s)) return Status::Error("max_run_s must be >= 0 (0: until stopped)" + Got(max_run_s));
  TD_RETURN_IF_ERROR(pipeline.Validate().WithContext("pipeline"));
  if (pipeline.poses == "truth") return Status::Error("pipeline.poses: a flight has no truth poses (gpsins|iekf|analytic|window)");
  TD_RETURN_IF_ERROR(planner.Validate().WithContext("planner/link"));
  if (monitor_enabled) TD_RETURN_IF_ERROR(monitor.Validate());
  return Status::Ok();
}

namespace {

// `dir`, or when it already holds a recording (a restart after a crash) the
// first free of dir-2, dir-3, ...: a recording never overwrites another, and
// never keeps the daemon from starting.
std::string FreeRecordDir(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec) || fs::is_empty(dir, ec)) return dir;
  for (int i = 2;; ++i) {
    const std::string d = dir + "-" + std::to_string(i);
    if (!fs::exists(d, ec)) return d;
  }
}

// The planner asks for candidates only after enable; the map exists once
// the origin is known.
class LateCandidates final : public planner::CandidateSource {
 public:
  void Set(const planner::CandidateSource* s) { source_.store(s); }
  std::vector<planner::Candidate> Candidates() const override {
    const planner::CandidateSource* s = source_.load();
    return s ? s->Candidates() : std::vector<planner::Candidate>();
  }

 private:
  std::atomic<const planner::CandidateSource*> source_{nullptr};
};

void WriteCameraCounters(Json& j, const capture::Camera& camera) {
  const capture::CameraCounters c = camera.counters();
  j.Key("camera").BeginObject().Key("device").Value(camera.description()).Key("connected").Value(camera.connected());
  j.Key("frames").Value(static_cast<double>(c.frames)).Key("incomplete").Value(static_cast<double>(c.incomplete));
  j.Key("wrong_size").Value(static_cast<double>(c.wrong_size)).Key("timeouts").Value(static_cast<double>(c.timeouts));
  j.Key("disconnects").Value(static_cast<double>(c.disconnects)).Key("reconnects").Value(static_cast<double>(c.reconnects));
  j.EndObject();
}

// The world frame of the map a restart continues: the snapshot's origin,
// which the config's capture.origin (when set) must match.
StatusOr<Geodetic> SnapshotOrigin(const FlightOptions& o, const std::string& snapshot) {
  map::ElevationMap scratch(o.pipeline.map);
  auto loaded = map::LoadSnapshot(snapshot, &scratch);
  if (!loaded.ok()) return loaded.status().WithContext("state: the previous map cannot be loaded");
  if (o.origin && (std::abs(o.origin->lat_deg - loaded->origin.lat_deg) > 1e-9 ||
                   std::abs(o.origin->lon_deg - loaded->origin.lon_deg) > 1e-9)) {
    return Status::Error("capture.origin differs from the origin of the map in " + snapshot + " (move it away to start afresh)");
  }
  LOG(INFO) << "flight: continuing the map in " << snapshot << " (" << loaded->blocks << " blocks)";
  return loaded->origin;
}

// The flight recording in `dir`, or the first free dir-N beside it (*used says which).
StatusOr<std::unique_ptr<SequenceRecorder>> StartRecording(const std::string& dir, const SequenceCamera& intr, const Geodetic& origin,
                                                           std::string* used) {
  *used = FreeRecordDir(dir);
  auto r = SequenceRecorder::Start(*used, intr, origin);
  if (r.ok()) LOG(INFO) << "flight: recording to " << *used << (*used != dir ? " (" + dir + " holds a recording)" : "");
  return r;
}

// The monitor's vehicle block: the last STATE in the world frame, and the camera's counters.
std::function<void(Json&)> MonitorVehicle(const StateFeed& feed, const LocalFrame& world, const capture::Camera& camera) {
  return [&feed, &world, &camera](Json& j) {
    j.Key("vehicle").BeginObject();
    if (const auto s = feed.last()) {
      const Eigen::Vector3d p = world.ToEnu(s->position);
      j.Key("east_m").Value(p.x()).Key("north_m").Value(p.y()).Key("up_m").Value(p.z());
      j.Key("speed_mps").Value(s->vel_ned_mps.norm());
    }
    j.EndObject();
    WriteCameraCounters(j, camera);
  };
}

// OUT/report.json of a flight.
void WriteFlightReport(const FlightOptions& o, const std::string& end, double wall_s, const FlightSource& source,
                       const Geodetic& origin, const capture::Camera& camera, const std::string& record_dir,
                       const PlannerStage& stage, const MissionRunner& run) {
  Json j;
  j.BeginObject().Key("mode").Value(std::string("flight")).Key("end").Value(end).Key("wall_s").Value(wall_s);
  j.Key("frames").Value(source.frames()).Key("frames_unstamped").Value(static_cast<double>(source.unstamped()));
  j.Key("origin").BeginObject().Key("lat_deg").Value(origin.lat_deg).Key("lon_deg").Value(origin.lon_deg);
  j.Key("height_m").Value(origin.height_m).EndObject();
  WriteCameraCounters(j, camera);
  if (!record_dir.empty()) j.Key("record_dir").Value(record_dir);
  const auto& pc = stage.counters();
  j.Key("link").BeginObject().Key("states").Value(static_cast<double>(pc.states));
  j.Key("states_rejected").Value(static_cast<double>(pc.states_rejected)).Key("waypoints_sent").Value(static_cast<double>(pc.waypoints_sent));
  j.Key("envelope_blocked").Value(static_cast<double>(pc.envelope_blocked)).EndObject();
  run.WriteCommonReport(j);
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
}

// One flight, built in dependency order: the camera, the STATE feed, the
// planner stage on its clock and the runner first (the planner runs from
// the start); the pipeline, the recording and the frame source once the
// world frame is known.
class FlightRig {
 public:
  FlightRig(const FlightOptions& o, const SequenceCamera& intr, const capture::CameraOptions& co,
            std::unique_ptr<capture::Camera> camera, const std::optional<Geodetic>& origin)
      : o_(o), intr_(intr), co_(co), camera_(std::move(camera)), stage_(StageOptions(o, origin), &clock_, &candidates_),
        run_("flight", stage_), t0_(std::chrono::steady_clock::now()) {}

  Status StartPlanner() {
    run_.CapturePlannerLog();
    stage_.SetStateObserver([this](const link::StateMsg& s) { feed_.Observe(s); });
    stage_.SetImuObserver([this](const ImuSample& s) { feed_.ObserveImu(s); });
    TD_RETURN_IF_ERROR(stage_.Open());
    run_.StartPlanner();
    return Status::Ok();
  }

  // Until the world frame is known the camera runs (reconnecting if need be)
  // and its frames are dropped. False: stopped or out of time first.
  bool WaitForOrigin(std::optional<Geodetic>* origin) {
    if (!*origin) {
      LOG(INFO) << "flight: waiting for the first valid STATE on "
                << (o_.planner.protocol == link::Protocol::kMavlink ? o_.planner.mavlink.url : o_.planner.serial.device) << " (the world origin)";
    }
    while (!*origin && !StopRequested() && !OutOfTime()) {
      (void)camera_->Grab();
      *origin = feed_.first();
    }
    return origin->has_value();
  }

  // The pipeline in the world frame (continuing the snapshot's map on a
  // resume), the recording, the frame source and the monitor.
  Status StartVision(const Geodetic& origin, bool resume, const std::string& snapshot) {
    origin_ = origin;
    world_.emplace(origin);
    pipeline_ = std::make_unique<Pipeline>(o_.pipeline, intr_.camera, intr_.cam_from_body, origin);
    if (resume) TD_RETURN_IF_ERROR(pipeline_->LoadMap(snapshot).WithContext("state: the previous map cannot be loaded"));
    if (!o_.record_dir.empty()) {
      auto r = StartRecording(o_.record_dir, intr_, origin, &record_dir_);
      if (!r.ok()) return r.status();
      recorder_ = std::move(*r);
      feed_.SetRecorder(recorder_.get());
    }
    map_candidates_ = std::make_unique<MapCandidates>(*pipeline_);
    candidates_.Set(map_candidates_.get());
    source_ = std::make_unique<FlightSource>(*camera_, feed_, o_.camera_latency_s, co_.frame_rate_hz, recorder_.get(), done_);
    run_.StartVision(*pipeline_, *source_);
    if (o_.monitor_enabled) {
      run_.StartMonitor(o_.monitor, *world_, MonitorVehicle(feed_, *world_, *camera_), [this] { return source_->frames(); },
                        o_.monitor_started);
    }
    return Status::Ok();
  }

  // Until landed, max_run_s or a stop request; snapshots on the way.
  std::string Fly(const std::string& snapshot) {
    MissionRunner::LoopOptions lo;
    lo.snapshot_path = snapshot;
    lo.snapshot_interval_s = o_.snapshot_interval_s;
    lo.now = [this] { return Elapsed(); };
    lo.stop = o_.stop;
    return run_.Loop(lo, [&](double) -> std::optional<std::string> {
      if (stage_.published_phase() == planner::Phase::kLanded) return "landed";
      if (OutOfTime()) return "max_run_s";
      return std::nullopt;
    });
  }

  // Stops every thread in order; with a pipeline, saves the map and writes the outputs.
  Status Finish(const std::string& end, const std::string& snapshot) {
    const Status pipeline_status = run_.Stop(done_);
    if (!source_) return pipeline_status;  // vision never started: nothing to save or write (a saved map stays as it was)
    const Status saved = pipeline_->SaveMap(snapshot);
    recorder_.reset();  // writes what is queued
    std::vector<Eigen::Vector2d> track;
    for (const Geodetic& g : feed_.track()) track.push_back(world_->ToEnu(g).head<2>());
    TD_RETURN_IF_ERROR(WriteMissionOutputs(o_.out_dir, *pipeline_, *world_, track, std::nullopt));
    WriteFlightReport(o_, end, Elapsed(), *source_, *origin_, *camera_, record_dir_, stage_, run_);
    LOG(INFO) << "flight: " << end << " after " << Elapsed() << " s, " << source_->frames() << " frames; map in " << snapshot
              << ", report in " << o_.out_dir << "/report.json";
    TD_RETURN_IF_ERROR(saved);
    return pipeline_status;
  }

 private:
  static PlannerStageOptions StageOptions(const FlightOptions& o, const std::optional<Geodetic>& origin) {
    PlannerStageOptions pso = o.planner;
    pso.origin = origin;
    return pso;
  }
  bool StopRequested() const { return o_.stop && o_.stop->load(); }
  double Elapsed() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count(); }
  bool OutOfTime() const { return o_.max_run_s > 0 && Elapsed() > o_.max_run_s; }

  const FlightOptions& o_;
  const SequenceCamera& intr_;
  const capture::CameraOptions co_;
  std::unique_ptr<capture::Camera> camera_;
  StateFeed feed_;
  LateCandidates candidates_;
  WallClock clock_;
  PlannerStage stage_;
  MissionRunner run_;
  const std::chrono::steady_clock::time_point t0_;
  std::atomic<bool> done_{false};
  std::optional<Geodetic> origin_;
  std::optional<LocalFrame> world_;
  std::unique_ptr<Pipeline> pipeline_;
  std::unique_ptr<SequenceRecorder> recorder_;
  std::string record_dir_;
  std::unique_ptr<MapCandidates> map_candidates_;
  std::unique_ptr<FlightSource> source_;
};

}  // namespace

Status RunFlight(const FlightOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  const SequenceCamera intr = *ReadCameraYaml(o.intrinsics_yaml);
  capture::CameraOptions co = o.camera;
  co.width = intr.camera.width();
  co.height = intr.camera.height();
  for (const std::string& d : {o.state_dir, o.out_dir}) TD_RETURN_IF_ERROR(CreateDirectories(d));
  // The world frame: the previous snapshot's (a restart continues its map), the config's, or the first fix.
  const std::string snapshot = o.state_dir + "/map.tdmap";
  std::error_code ec;
  bool resume = fs::exists(snapshot, ec);
  std::optional<Geodetic> origin = o.origin;
  if (resume) {
    auto saved_origin = SnapshotOrigin(o, snapshot);
    if (saved_origin.ok()) {
      origin = *saved_origin;
    } else if (saved_origin.status().message().find("capture.origin differs") != std::string::npos) {
      return saved_origin.status();  // a configuration conflict, not damage: the operator decides
    } else {
      auto moved = QuarantineSnapshot(snapshot, o.on_corrupt, saved_origin.status(), "flight");
      if (!moved.ok()) return moved.status();
      resume = false;
    }
  }
  auto camera = capture::OpenCamera(co);
  if (!camera.ok()) return camera.status();
  LOG(INFO) << "flight: " << (*camera)->description();

  FlightRig rig(o, intr, co, std::move(*camera), origin);
  TD_RETURN_IF_ERROR(rig.StartPlanner());
  if (!rig.WaitForOrigin(&origin)) {
    (void)rig.Finish("", snapshot);
    LOG(INFO) << "flight: stopped before the first valid STATE; no map";
    return Status::Ok();
  }
  if (const Status s = rig.StartVision(*origin, resume, snapshot); !s.ok()) {
    (void)rig.Finish("", snapshot);  // no outputs: the run never started
    return s;
  }
  return rig.Finish(rig.Fly(snapshot), snapshot);
}

}  // namespace touchdown
