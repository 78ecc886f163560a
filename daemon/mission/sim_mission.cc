#include "daemon/mission/sim_mission.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <thread>

#include <Eigen/Geometry>

#include <glog/logging.h>

#include "daemon/mission/mission_runner.h"
#include "daemon/mission/monitor_flood.h"
#include "daemon/mission/mission_support.h"
#include "daemon/mission/report.h"
#include "daemon/mission/sim_operator.h"
#include "daemon/options/world_config.h"
#include "daemon/pipeline/sim_camera.h"
#include "map/export.h"
#include "map/snapshot.h"
#include "modules/capture/sequence.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"
#include "sim/geotiff.h"
#include "sim/gpsins.h"
#include "sim/render_sequence.h"
#include "sim/renderer.h"
#include "sim/safe_mask.h"
#include "sim/georaster.h"
#include "sim/world.h"
#include "modules/common/files.h"

namespace touchdown {
namespace fs = std::filesystem;

Status SimMissionOptions::Validate() const {
  if (world_yaml.empty()) return Status::Error("sim.world: a world YAML is needed");
  auto job = LoadRenderJob(world_yaml);  // --check-config reads it too
  if (!job.ok()) return job.status().WithContext("sim.world");
  // The rasters it names are opened as the run would (issue 25: a missing DEM passed --check-config).
  const std::pair<const char*, std::string> rasters[] = {{"terrain.dem", job->world.dem_path},
                                                         {"appearance.ortho", job->world.appearance.ortho_path}};
  for (const auto& [key, path] : rasters) {
    if (path.empty()) continue;
    if (auto r = sim::GeoRaster::Open(path); !r.ok()) return r.status().WithContext(std::string("sim.world ") + world_yaml + ": " + key);
  }
  if (out_dir.empty()) return Status::Error("sim.out_dir must not be empty");
  if (!(enable_agl_m >= 20 && enable_agl_m <= 500)) return Status::Error("sim.enable_agl_m must be in [20, 500]" + Got(enable_agl_m));
  if (!(clock_rate > 0 && clock_rate <= 100)) return Status::Error("sim.clock_rate must be in (0, 100]" + Got(clock_rate));
  if (!(auto_approve_s == -1 || (auto_approve_s >= 0 && auto_approve_s <= 86400))) {
    return Status::Error("sim.auto_approve_s must be -1 (wait for an operator) or in [0, 86400]" + Got(auto_approve_s));
  }
  if (!(auto_reject_s == -1 || (auto_reject_s >= 0 && auto_reject_s <= 86400))) {
    return Status::Error("sim.auto_reject_s must be -1 (off) or in [0, 86400]" + Got(auto_reject_s));
  }
  if (auto_approve_s >= 0 && auto_reject_s >= 0) return Status::Error("sim.auto_approve_s and sim.auto_reject_s: at most one may be >= 0");
  if (!(resource_sample_s > 0 && resource_sample_s <= 3600)) return Status::Error("sim.resource_sample_s must be in (0, 3600]" + Got(resource_sample_s));
  if (monitor_enabled) TD_RETURN_IF_ERROR(monitor.Validate());
  TD_RETURN_IF_ERROR(InRange("sim.max_mission_s", max_mission_s, 0, 1e6));
  TD_RETURN_IF_ERROR(ValidateOnCorrupt(on_corrupt));
  TD_RETURN_IF_ERROR(ValidateFaults(faults));
  for (const SimFault& f : faults) {
    if (f.kind == SimFault::Kind::kMonitorFlood && !monitor_enabled) return Status::Error("sim.faults: monitor_flood needs the monitor");
  }
  TD_RETURN_IF_ERROR(pipeline.Validate().WithContext("pipeline"));
  return Status::Ok();
}

namespace {

// The world's truth rasters in DIR (dem.tif, safe_mask.tif, as a sequence's
// truth/ holds them); returns the safe mask the landing is judged by.
StatusOr<sim::Grid<uint8_t>> WriteTruth(const sim::RenderJob& job, const sim::World& world, const std::string& dir) {
  const std::string wkt = world.frame().TmercWkt();
  TD_RETURN_IF_ERROR(sim::WriteGeoTiff(dir + "/dem.tif", world.heights(), wkt, job.world.origin.height_m,
                                       "elevation [m]: ENU up + origin height"));
  sim::SafeMaskOptions mo = job.safe_mask;
  mo.threads = job.world.threads;
  sim::Grid<uint8_t> mask = sim::ComputeSafeMask(world.heights(), mo);
  TD_RETURN_IF_ERROR(sim::WriteGeoTiff(dir + "/safe_mask.tif", mask, wkt, "safe landing site (1) per DESIGN §4"));
  return mask;
}

// The mission's world: the job, the built world, and its safe mask (the
// truth rasters written to OUT/truth/ first, as a sequence's truth/ holds them).
struct SimWorld {
  sim::RenderJob job;
  std::unique_ptr<sim::World> world;
  sim::Grid<uint8_t> mask;
  // The safe mask's cell under a world ENU point (outside the mask: unsafe).
  bool TruthSafeAt(const Eigen::Vector2d& xy) const {
    const int i = static_cast<int>(std::lround((xy.x() - mask.x0) / mask.spacing));
    const int j = static_cast<int>(std::lround((xy.y() - mask.y0) / mask.spacing));
    return i >= 0 && j >= 0 && i < mask.nx && j < mask.ny && mask.at(i, j) > 0;
  }
};

StatusOr<SimWorld> PrepareWorld(const SimMissionOptions& o) {
  auto job = LoadRenderJob(o.world_yaml);
  if (!job.ok()) return job.status();
  TD_RETURN_IF_ERROR(CreateDirectories(o.out_dir + "/truth"));
  TD_RETURN_IF_ERROR(CreateDirectories(o.state_dir));
  LOG(INFO) << "sim: building the world from " << o.world_yaml;
  auto world = sim::World::Build(job->world);
  if (!world.ok()) return world.status();
  auto mask = WriteTruth(*job, **world, o.out_dir + "/truth");
  if (!mask.ok()) return mask.status();
  return SimWorld{std::move(*job), std::move(*world), std::move(*mask)};
}

// The flight model hovering at `start`; its ground is the world's terrain.
sim::FlightSimOptions FlightModel(const SimWorld& w, const Geodetic& start, double ground_height_m, const SimWorldFrames& frames) {
  sim::FlightSimOptions fso;
  fso.start = start;
  fso.ground_height_m = ground_height_m - 1;  // validation only: the terrain below is the ground
  fso.start_yaw_deg = w.job.flight.heading_deg;
  fso.seed = w.job.world.seed;
  const sim::World* world = w.world.get();
  fso.ground_z_fn = [world, frames](double e, double n) {
    const Eigen::Vector3d p = frames.SimToWorld({e, n, 0});
    if (!world->Contains(p.x(), p.y())) return -1e9;
    return frames.WorldToSim({p.x(), p.y(), world->HeightAt(p.x(), p.y())}).z();
  };
  return fso;
}

// What the mission loop records besides ending it: the track (1 s apart) and the resident memory.
class MissionLog {
 public:
  MissionLog(double t_start, double sample_s) : t_start_(t_start), sample_s_(sample_s), next_sample_(t_start) {}
  void Record(double now, const Eigen::Vector2d& xy) {
    if (now >= next_track_) {
      track_.push_back(xy);
      next_track_ = now + 1.0;
    }
    if (now >= next_sample_) {
      rss_.emplace_back(now - t_start_, ResidentMegabytes());
      next_sample_ = now + sample_s_;
    }
  }
  std::vector<Eigen::Vector2d>& track() { return track_; }
  void WriteResources(Json& j) const {
    j.Key("resources").BeginObject().Key("rss_mb").BeginArray();
    for (const auto& [t, mb] : rss_) j.BeginArray().Value(t).Value(mb).EndArray();
    j.EndArray().EndObject();
  }

 private:
  double t_start_, sample_s_, next_sample_, next_track_ = 0;
  std::vector<std::pair<double, double>> rss_;  // (mission s, MiB)
  std::vector<Eigen::Vector2d> track_;
};

struct SimOutcome {
  std::string end;  // landed, aborted, timed_out, stopped
  bool landed = false, truth_safe = false;
  bool planner_landed = false;  // the planner recognised the contact (its descent stalled on the ground)
  Eigen::Vector3d landing = Eigen::Vector3d::Zero();  // world ENU where the vehicle ended
  double mission_s = 0;
  int frames = 0, rejections = 0;
  // A continued map (sim.resume): where from and what it held at the start; or the snapshot quarantined instead.
  struct Resumed {
    std::string from, quarantined;
    int blocks = 0, candidates = 0;
  } resumed;
  const FaultCampaign* faults = nullptr;
};

// OUT/report.json and the closing log line.
void WriteSimReport(const SimMissionOptions& o, const sim::RenderJob& job, const SimOutcome& out, const MissionRunner& run,
                    const MissionLog& log) {
  Json j;
  j.BeginObject();
  j.Key("mode").Value(std::string("sim")).Key("end").Value(out.end);
  j.Key("landed").Value(out.landed).Key("planner_landed").Value(out.planner_landed);
  j.Key("timed_out").Value(out.end == "timed_out");
  j.Key("landing_east_m").Value(out.landing.x()).Key("landing_north_m").Value(out.landing.y());
  j.Key("landing_height_m").Value(out.landing.z() + job.world.origin.height_m);
  j.Key("landing_site_truth_safe").Value(out.truth_safe);
  j.Key("mission_s").Value(out.mission_s).Key("frames").Value(out.frames);
  run.WriteCommonReport(j);
  j.Key("operator_rejections").Value(out.rejections);
  j.Key("resumed").BeginObject().Key("from").Value(out.resumed.from).Key("blocks").Value(out.resumed.blocks);
  j.Key("candidates").Value(out.resumed.candidates).Key("quarantined").Value(out.resumed.quarantined).EndObject();
  if (out.faults && !out.faults->empty()) out.faults->WriteJson(j);
  log.WriteResources(j);
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  LOG(INFO) << "sim: " << (out.end == "timed_out" ? "timed out" : out.end) << " at E " << out.landing.x()
            << " N " << out.landing.y() << " (truth-safe: " << (out.truth_safe ? "yes" : "no") << ") after " << out.mission_s
            << " s, " << out.frames << " frames; wrote " << o.out_dir << "/report.json, map.png, truth/";
}

// Where the mission starts: the vehicle hovering enable_agl_m above flight.start_m.
struct StartPoint {
  Geodetic start, ground;
};
StatusOr<StartPoint> MissionStart(const SimMissionOptions& o, const SimWorld& sw) {
  const sim::World& world = *sw.world;
  const double e0 = sw.job.flight.start_east_m, n0 = sw.job.flight.start_north_m;
  if (!world.Contains(e0, n0)) return Status::Error("flight.start_m is outside the world");
  const double ground0 = world.HeightAt(e0, n0);
  return StartPoint{world.frame().ToGeodetic({e0, n0, ground0 + o.enable_agl_m}), world.frame().ToGeodetic({e0, n0, ground0})};
}

// Everything one sim mission runs, built in dependency order (each part
// holds references to the ones before): the pty pair with the flight
// computer on one end and the daemon on the other, one clock, the pipeline
// and its candidates, the planner stage, the runner, the camera.
class SimRig {
 public:
  SimRig(const SimMissionOptions& o, const SimWorld& sw, const StartPoint& at)
      : o_(o), sw_(sw), sim_frame_(at.start), frames_{sw.world->frame(), sim_frame_},
        bridge_(o.state_dir + "/sim-fc", o.state_dir + "/sim-vision"), clock_(Timestamp::FromSeconds(1000), o.clock_rate),
        fc_(FcOptions(o, FlightModel(sw, at.start, at.ground.height_m, frames_), bridge_), FcSerial(bridge_), &clock_),
        pipeline_(o.pipeline, sw.job.camera, sim::JobCamFromBody(sw.job), sw.job.world.origin), candidates_(pipeline_),
        stage_(StageOptions(o, sw, at, bridge_), &clock_, &candidates_), run_("sim", stage_),
        camera_(sw.job, *sw.world, fc_, &clock_, frames_, done_) {}

  Status Start() {
    TD_RETURN_IF_ERROR(Resume());
    TD_RETURN_IF_ERROR(bridge_.Start());
    TD_RETURN_IF_ERROR(fc_.Start());
    run_.CapturePlannerLog();
    TD_RETURN_IF_ERROR(stage_.Open());
    camera_.SetStart(clock_.Now() + 1.0);
    if (o_.pace_to_pipeline) camera_.PaceTo([this] { return pipeline_.capture_backlog() > 0; }, &clock_);
    run_.StartVision(pipeline_, camera_);
    run_.StartPlanner();
    if (o_.monitor_enabled) {
      auto vehicle = [this](Json& j) {
        const auto snap = fc_.snapshot();
        const Eigen::Vector3d p = frames_.SimToWorld(snap.enu);
        j.Key("vehicle").BeginObject().Key("east_m").Value(p.x()).Key("north_m").Value(p.y()).Key("up_m").Value(p.z());
        j.Key("speed_mps").Value(snap.velocity.norm()).Key("landed").Value(snap.landed).EndObject();
      };
      run_.StartMonitor(o_.monitor, sw_.world->frame(), vehicle, [this] { return camera_.frames(); }, [this](int port) {
        monitor_port_ = port;
        if (o_.monitor_started) o_.monitor_started(port);
      });
    }
    return Status::Ok();
  }

  // The mission: watch, approve (or reject) when the config says so, end on
  // landing, timeout or a stop request; then stop everything in order and
  // save the map. Returns the run's status; *out and *log what happened.
  Status Fly(SimOutcome* out, MissionLog** log_out) {
    const double t_start = clock_.Now().seconds();
    SimOperator op(o_.auto_approve_s, o_.auto_reject_s, [this](link::OperatorCommand c) {
      if (o_.planner.protocol == link::Protocol::kMavlink) (void)stage_.InjectOperator(c);
      else fc_.RelayOperator(c);
    });
    log_ = std::make_unique<MissionLog>(t_start, o_.resource_sample_s);
    MissionRunner::LoopOptions lo;
    lo.snapshot_path = o_.state_dir + "/map.tdmap";
    lo.snapshot_interval_s = o_.snapshot_interval_s;
    lo.now = [this] { return clock_.Now().seconds(); };
    lo.stop = o_.stop;
    campaign_ = std::make_unique<FaultCampaign>(o_.faults, Hooks(), o_.planner.planner.state_hold_timeout_s,
                                                o_.planner.planner.state_abort_timeout_s, o_.out_dir);
    FaultCampaign& campaign = *campaign_;
    out->faults = campaign_.get();
    double abort_since = -1, contact_since = -1;
    out->end = run_.Loop(lo, [&](double now) -> std::optional<std::string> {
      const auto snap = fc_.snapshot();
      log_->Record(now, frames_.SimToWorld(snap.enu).head<2>());
      const planner::Phase phase = stage_.published_phase();
      op.Watch(now, phase == planner::Phase::kHoldForApproval);
      if (!campaign.empty()) campaign.Tick(t_start, now, Probe());
      // On the ground: the mission ends once the planner has seen the contact
      // too (it commands the landing hold from then on), or a while after.
      if (snap.landed && contact_since < 0) contact_since = now;
      if (snap.landed && phase == planner::Phase::kLanded) {
        out->planner_landed = true;
        return "landed";
      }
      if (contact_since >= 0 && now - contact_since > o_.planner.planner.contact_settle_s + 10) return "landed";
      // ABORT is final: the flight computer is given a few seconds to obey, then the mission ends.
      if (phase != planner::Phase::kAbort) abort_since = -1;
      if (phase == planner::Phase::kAbort && abort_since < 0) abort_since = now;
      if (abort_since >= 0 && now - abort_since > 3 && (campaign.empty() || campaign.all_decided())) return "aborted";
      if (now - t_start > o_.max_mission_s) return "timed_out";
      return std::nullopt;
    });
    out->mission_s = clock_.Now().seconds() - t_start;
    if (!campaign.empty()) campaign.Finish(clock_.Now().seconds(), Probe());
    const Status pipeline_status = run_.Stop(done_);
    const auto last = fc_.snapshot();
    fc_.Stop();
    bridge_.Stop();
    out->landed = last.landed;
    out->landing = frames_.SimToWorld(last.enu);
    out->truth_safe = last.landed && sw_.TruthSafeAt(out->landing.head<2>());
    out->frames = camera_.frames();
    out->rejections = op.rejections();
    out->resumed = resumed_;
    *log_out = log_.get();
    TD_RETURN_IF_ERROR(pipeline_.SaveMap(o_.state_dir + "/map.tdmap"));
    return pipeline_status;
  }

  const Pipeline& pipeline() const { return pipeline_; }
  const MissionRunner& runner() const { return run_; }

 private:
  // sim.resume: the state dir's snapshot, when there is one, continues
  // (it must be of this world); one that cannot be loaded goes by on_corrupt.
  Status Resume() {
    const std::string snapshot = o_.state_dir + "/map.tdmap";
    std::error_code ec;
    if (!o_.resume || !fs::exists(snapshot, ec)) return Status::Ok();
    // The pipeline's own load checks the snapshot's origin against this world's.
    const Status s = pipeline_.LoadMap(snapshot);
    if (!s.ok() && s.message().find("from another origin") != std::string::npos) {
      return s.WithContext("sim.resume: the map is of another world; move it away to start afresh");
    }
    if (!s.ok()) {
      auto moved = QuarantineSnapshot(snapshot, o_.on_corrupt, s, "sim: the previous map cannot be loaded");
      if (!moved.ok()) return moved.status();
      resumed_.quarantined = *moved;
      return Status::Ok();
    }
    resumed_.from = snapshot;
    resumed_.blocks = static_cast<int>(pipeline_.elevation_map().block_count());
    resumed_.candidates = static_cast<int>(candidates_.Candidates().size());
    LOG(INFO) << "sim: continuing the map in " << snapshot << " (" << resumed_.blocks << " blocks, " << resumed_.candidates
              << " candidates)";
    return Status::Ok();
  }

  // What the fault campaign reads each tick.
  MissionProbe Probe() const {
    MissionProbe p;
    p.phase = stage_.published_phase();
    for (const auto& [cause, n] : pipeline_.frames_skipped()) p.frames_lost += n;
    p.frames_lost += pipeline_.depth_frames_refused();
    for (const auto& [flag, n] : pipeline_.stamp_flags()) p.frames_flagged += n;
    for (const StageStats& st : pipeline_.stats())
      if (st.name == "mapping") p.frames_mapped = st.items;
    const PlannerStage::Health h = stage_.health();
    p.jumps_rejected = h.counters.state_jumps_rejected;
    p.jumps_accepted = h.counters.state_jumps_accepted;
    p.garbage_bytes = h.decoder.garbage_bytes;
    p.bad_crc = h.decoder.bad_crc;
    return p;
  }

  // How the fault campaign injects: into the camera, the flight computer, the link and the monitor.
  FaultHooks Hooks() {
    FaultHooks h;
    h.stall_camera = [this](double until) { camera_.StallUntil(until); };
    h.withhold_gpsins = [this](double until) { camera_.WithholdGpsInsUntil(until); };
    h.corrupt_frames = [this](int n) { camera_.CorruptNext(n); };
    h.state_offset = [this](const Eigen::Vector3d& d) { fc_.SetStateOffset(d); };
    h.state_output = [this](bool on) { fc_.SetStateOutput(on); };
    h.link_garbage = [this](int bytes, int bad_frames) {
      std::mt19937 rng(static_cast<uint32_t>(bytes) * 7919u + 1);
      std::vector<uint8_t> garbage(static_cast<size_t>(bytes));
      for (auto& b : garbage) b = static_cast<uint8_t>(rng());
      bridge_.InjectToB(garbage);
      link::StateMsg far;  // somewhere else entirely: were it decoded, it would be a jump
      far.lat_rad = 0.1;
      far.lon_rad = 0.2;
      far.height_m = 5000;
      far.status = 3;
      for (int k = 0; k < bad_frames; ++k) {
        std::vector<uint8_t> f = link::Encode(far);
        f.back() ^= 0x5a;  // the CRC's last byte
        bridge_.InjectToB(f);
      }
    };
    h.monitor_flood = [this](int connections, double sim_s) {
      return StartMonitorFlood(monitor_port_.load(), connections, sim_s / o_.clock_rate);
    };
    h.candidates = [this] {
      std::vector<uint64_t> ids;
      for (const planner::Candidate& c : candidates_.Candidates()) ids.push_back(c.id);
      return ids;
    };
    return h;
  }

  static link::SerialOptions FcSerial(const link::PtyBridge& bridge) {
    link::SerialOptions s;
    s.device = bridge.path_a();
    s.reopen_interval_s = 0.05;
    return s;
  }
  // A pty's serial URL. The state dir may be relative (config/sim-mavlink.yaml's
  // touchdown-state); a serial URL's device must be absolute.
  static std::string PtyUrl(const std::string& path) { return "serial://" + fs::absolute(path).lexically_normal().string() + ":115200"; }
  // link.protocol mavlink: the flight computer is a PX4 (ArduPilot) in offboard on the pty's other end.
  static sim::FlightSimOptions FcOptions(const SimMissionOptions& o, sim::FlightSimOptions fso, const link::PtyBridge& bridge) {
    if (o.planner.protocol == link::Protocol::kMavlink) {
      fso.protocol = link::Protocol::kMavlink;
      fso.mavlink = o.planner.mavlink;
      fso.mavlink.url = PtyUrl(bridge.path_a());
      fso.mavlink.reopen_interval_s = 0.05;
      fso.autopilot.autopilot = o.planner.mavlink.autopilot;
    }
    return fso;
  }
  static PlannerStageOptions StageOptions(const SimMissionOptions& o, const SimWorld& sw, const StartPoint& at,
                                          const link::PtyBridge& bridge) {
    PlannerStageOptions pso = o.planner;
    pso.serial.device = bridge.path_b();
    if (pso.protocol == link::Protocol::kMavlink) {
      pso.mavlink.url = PtyUrl(bridge.path_b());  // the sim's pty, whatever the config named
      pso.mavlink.reopen_interval_s = 0.05;
    }
    pso.origin = sw.job.world.origin;
    pso.enable_ground_height_m = at.ground.height_m;
    return pso;
  }

  const SimMissionOptions& o_;
  const SimWorld& sw_;
  const LocalFrame sim_frame_;
  const SimWorldFrames frames_;
  link::PtyBridge bridge_;
  WallClock clock_;
  sim::FlightComputerSim fc_;
  Pipeline pipeline_;
  MapCandidates candidates_;
  PlannerStage stage_;
  MissionRunner run_;
  std::atomic<bool> done_{false};
  SimCamera camera_;
  std::unique_ptr<MissionLog> log_;
  std::unique_ptr<FaultCampaign> campaign_;
  std::atomic<int> monitor_port_{0};
  SimOutcome::Resumed resumed_;
};

}  // namespace

Status RunSimMission(const SimMissionOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto sw = PrepareWorld(o);
  if (!sw.ok()) return sw.status();
  auto at = MissionStart(o, *sw);
  if (!at.ok()) return at.status();
  SimRig rig(o, *sw, *at);
  TD_RETURN_IF_ERROR(rig.Start());
  SimOutcome out;
  MissionLog* log = nullptr;
  const Status status = rig.Fly(&out, &log);
  if (!log) return status;
  // Outputs (the map is saved; a pipeline error is the run's status, after them).
  log->track().push_back(out.landing.head<2>());
  TD_RETURN_IF_ERROR(WriteMissionOutputs(o.out_dir, rig.pipeline(), sw->world->frame(), log->track(),
                                         out.landed ? std::optional<Eigen::Vector2d>(out.landing.head<2>()) : std::nullopt));
  WriteSimReport(o, sw->job, out, rig.runner(), *log);
  return status;
}

}  // namespace touchdown
