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
  if (!(snapshot_interval_s > 0) || !std::isfinite(snapshot_interval_s)) return Status::Error("state.snapshot_interval_s must be > 0" + Got(snapshot_interval_s));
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
  if (!loaded.ok()) return loaded.status().WithContext("state: the previous map cannot be loaded (move it away to start afresh)");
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

}  // namespace

Status RunFlight(const FlightOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  const SequenceCamera intr = *ReadCameraYaml(o.intrinsics_yaml);
  capture::CameraOptions co = o.camera;
  co.width = intr.camera.width();
  co.height = intr.camera.height();
  std::error_code ec;
  for (const std::string& d : {o.state_dir, o.out_dir}) TD_RETURN_IF_ERROR(CreateDirectories(d));
  // The world frame: the previous snapshot's (a restart continues its map), the config's, or the first fix.
  const std::string snapshot = o.state_dir + "/map.tdmap";
  const bool resume = fs::exists(snapshot, ec);
  std::optional<Geodetic> origin = o.origin;
  if (resume) {
    auto saved_origin = SnapshotOrigin(o, snapshot);
    if (!saved_origin.ok()) return saved_origin.status();
    origin = *saved_origin;
  }

  auto camera_or = capture::OpenCamera(co);
  if (!camera_or.ok()) return camera_or.status();
  std::unique_ptr<capture::Camera> camera = std::move(*camera_or);
  LOG(INFO) << "flight: " << camera->description();

  StateFeed feed;
  LateCandidates candidates;
  WallClock clock;
  PlannerStageOptions pso = o.planner;
  pso.origin = origin;
  PlannerStage stage(pso, &clock, &candidates);
  MissionRunner run("flight", stage);
  run.CapturePlannerLog();
  stage.SetStateObserver([&](const link::StateMsg& s) { feed.Observe(s); });
  TD_RETURN_IF_ERROR(stage.Open());
  run.StartPlanner();
  auto stop_requested = [&] { return o.stop && o.stop->load(); };
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  auto out_of_time = [&] { return o.max_run_s > 0 && elapsed() > o.max_run_s; };
  std::atomic<bool> done{false};

  // Until the world frame is known the camera runs (reconnecting if need be) and its frames are dropped.
  if (!origin) LOG(INFO) << "flight: waiting for the first valid STATE on " << pso.serial.device << " (the world origin)";
  while (!origin && !stop_requested() && !out_of_time()) {
    (void)camera->Grab();
    origin = feed.first();
  }
  if (!origin) {
    (void)run.Stop(done);
    LOG(INFO) << "flight: stopped before the first valid STATE; no map";
    return Status::Ok();
  }
  const LocalFrame world(*origin);
  Pipeline pipeline(o.pipeline, intr.camera, intr.cam_from_body, *origin);
  Status setup = Status::Ok();
  if (resume) setup = pipeline.LoadMap(snapshot).WithContext("state: the previous map cannot be loaded");
  std::unique_ptr<SequenceRecorder> recorder;
  std::string record_dir;
  if (setup.ok() && !o.record_dir.empty()) {
    auto r = StartRecording(o.record_dir, intr, *origin, &record_dir);
    if (r.ok()) {
      recorder = std::move(*r);
      feed.SetRecorder(recorder.get());
    } else {
      setup = r.status();
    }
  }
  if (!setup.ok()) {
    (void)run.Stop(done);
    return setup;
  }
  MapCandidates map_candidates(pipeline);
  candidates.Set(&map_candidates);

  FlightSource source(*camera, feed, o.camera_latency_s, co.frame_rate_hz, recorder.get(), done);
  run.StartVision(pipeline, source);
  if (o.monitor_enabled) {
    run.StartMonitor(o.monitor, world, MonitorVehicle(feed, world, *camera), [&] { return source.frames(); }, o.monitor_started);
  }

  MissionRunner::LoopOptions lo;
  lo.snapshot_path = snapshot;
  lo.snapshot_interval_s = o.snapshot_interval_s;
  lo.now = elapsed;
  lo.stop = o.stop;
  const std::string end = run.Loop(lo, [&](double) -> std::optional<std::string> {
    if (stage.published_phase() == planner::Phase::kLanded) return "landed";
    if (out_of_time()) return "max_run_s";
    return std::nullopt;
  });
  const Status pipeline_status = run.Stop(done);
  const Status saved = pipeline.SaveMap(snapshot);
  recorder.reset();  // writes what is queued

  std::vector<Eigen::Vector2d> track;
  for (const Geodetic& g : feed.track()) track.push_back(world.ToEnu(g).head<2>());
  TD_RETURN_IF_ERROR(WriteMissionOutputs(o.out_dir, pipeline, world, track, std::nullopt));
  WriteFlightReport(o, end, elapsed(), source, *origin, *camera, record_dir, stage, run);
  LOG(INFO) << "flight: " << end << " after " << elapsed() << " s, " << source.frames() << " frames; map in " << snapshot
            << ", report in " << o.out_dir << "/report.json";
  TD_RETURN_IF_ERROR(saved);
  return pipeline_status;
}

}  // namespace touchdown
