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
#include "daemon/mission/mission_support.h"
#include "daemon/mission/report.h"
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
#include "sim/world.h"

namespace touchdown {
namespace fs = std::filesystem;

Status SimMissionOptions::Validate() const {
  if (world_yaml.empty()) return Status::Error("sim.world: a world YAML is needed");
  if (auto job = LoadRenderJob(world_yaml); !job.ok()) return job.status().WithContext("sim.world");  // --check-config reads it too
  if (out_dir.empty()) return Status::Error("sim.out_dir must not be empty");
  if (!(enable_agl_m >= 20 && enable_agl_m <= 500)) return Status::Error("sim.enable_agl_m must be in [20, 500]" + Got(enable_agl_m));
  if (!(clock_rate > 0 && clock_rate <= 100)) return Status::Error("sim.clock_rate must be in (0, 100]" + Got(clock_rate));
  if (!std::isfinite(auto_approve_s)) return Status::Error("sim.auto_approve_s must be finite (< 0: wait for an operator)" + Got(auto_approve_s));
  if (!std::isfinite(auto_reject_s)) return Status::Error("sim.auto_reject_s must be finite (< 0: off)" + Got(auto_reject_s));
  if (auto_approve_s >= 0 && auto_reject_s >= 0) return Status::Error("sim.auto_approve_s and sim.auto_reject_s: at most one may be >= 0");
  if (!(resource_sample_s > 0 && resource_sample_s <= 3600)) return Status::Error("sim.resource_sample_s must be in (0, 3600]" + Got(resource_sample_s));
  if (monitor_enabled) TD_RETURN_IF_ERROR(monitor.Validate());
  if (!(max_mission_s > 0)) return Status::Error("sim.max_mission_s must be > 0" + Got(max_mission_s));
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

// The simulated operator at the flight computer: approves a held site
// sim.auto_approve_s into the hold (once), or rejects each held site
// sim.auto_reject_s into its hold so the search goes on (the soak).
class SimOperator {
 public:
  SimOperator(const SimMissionOptions& o, sim::FlightComputerSim& fc) : o_(o), fc_(fc) {}
  void Watch(double now, bool holding) {
    if (!holding) rejected_this_hold_ = false;
    if (o_.auto_reject_s >= 0 && holding && !rejected_this_hold_) {
      if (hold_since_ < 0) hold_since_ = now;
      if (now - hold_since_ >= o_.auto_reject_s) {
        fc_.RelayOperator(link::OperatorCommand::kRejectSite);
        ++rejections_;
        rejected_this_hold_ = true;
        hold_since_ = -1;
      }
    }
    if (o_.auto_approve_s >= 0 && !approved_ && holding) {
      if (hold_since_ < 0) hold_since_ = now;
      if (now - hold_since_ >= o_.auto_approve_s) {
        fc_.RelayOperator(link::OperatorCommand::kApproveLanding);
        LOG(INFO) << "sim: operator approval relayed (sim.auto_approve_s)";
        approved_ = true;
      }
    }
  }
  int rejections() const { return rejections_; }

 private:
  const SimMissionOptions& o_;
  sim::FlightComputerSim& fc_;
  double hold_since_ = -1;
  bool approved_ = false, rejected_this_hold_ = false;
  int rejections_ = 0;
};

}  // namespace

Status RunSimMission(const SimMissionOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto job_or = LoadRenderJob(o.world_yaml);
  if (!job_or.ok()) return job_or.status();
  const sim::RenderJob& job = *job_or;
  std::error_code ec;
  fs::create_directories(o.out_dir + "/truth", ec);
  if (ec) return Status::Error(o.out_dir + ": cannot create (" + ec.message() + ")");
  fs::create_directories(o.state_dir, ec);
  if (ec) return Status::Error(o.state_dir + ": cannot create (" + ec.message() + ")");
  LOG(INFO) << "sim: building the world from " << o.world_yaml;
  auto world_or = sim::World::Build(job.world);
  if (!world_or.ok()) return world_or.status();
  const sim::World& world = **world_or;
  const LocalFrame& wf = world.frame();
  // Truth products first (as in a sequence's truth/).
  auto mask_or = WriteTruth(job, world, o.out_dir + "/truth");
  if (!mask_or.ok()) return mask_or.status();
  const sim::Grid<uint8_t>& mask = *mask_or;

  // The vehicle starts hovering above flight.start_m.
  const double e0 = job.flight.start_east_m, n0 = job.flight.start_north_m;
  if (!world.Contains(e0, n0)) return Status::Error("flight.start_m is outside the world");
  const double ground0 = world.HeightAt(e0, n0);
  const Geodetic start = wf.ToGeodetic({e0, n0, ground0 + o.enable_agl_m});
  const Geodetic ground_start = wf.ToGeodetic({e0, n0, ground0});

  // The serial link: a pty pair; the flight computer on one end, the daemon on the other.
  link::PtyBridge bridge(o.state_dir + "/sim-fc", o.state_dir + "/sim-vision");
  TD_RETURN_IF_ERROR(bridge.Start());
  WallClock clock(Timestamp::FromSeconds(1000), o.clock_rate);
  sim::FlightSimOptions fso;
  fso.start = start;
  fso.ground_height_m = ground_start.height_m - 1;  // validation only: the terrain below is the ground
  fso.start_yaw_deg = job.flight.heading_deg;
  fso.seed = job.world.seed;
  const LocalFrame sim_frame(start);
  const SimWorldFrames frames{wf, sim_frame};
  fso.ground_z_fn = [&](double e, double n) {
    const Eigen::Vector3d w = frames.SimToWorld({e, n, 0});
    if (!world.Contains(w.x(), w.y())) return -1e9;
    return frames.WorldToSim({w.x(), w.y(), world.HeightAt(w.x(), w.y())}).z();
  };
  link::SerialOptions fc_serial;
  fc_serial.device = bridge.path_a();
  fc_serial.reopen_interval_s = 0.05;
  sim::FlightComputerSim fc(fso, fc_serial, &clock);
  TD_RETURN_IF_ERROR(fc.Start());

  Pipeline pipeline(o.pipeline, job.camera, sim::JobCamFromBody(job), job.world.origin);
  MapCandidates candidates(pipeline);
  PlannerStageOptions pso = o.planner;
  pso.serial.device = bridge.path_b();
  pso.origin = job.world.origin;
  pso.enable_ground_height_m = ground_start.height_m;
  PlannerStage stage(pso, &clock, &candidates);
  MissionRunner run("sim", stage);
  run.CapturePlannerLog();
  TD_RETURN_IF_ERROR(stage.Open());

  std::atomic<bool> done{false};
  SimCamera camera(job, world, fc, &clock, frames, done);
  camera.SetStart(clock.Now() + 1.0);
  if (o.pace_to_pipeline) camera.PaceTo([&pipeline] { return pipeline.capture_backlog() > 0; }, &clock);
  run.StartVision(pipeline, camera);
  run.StartPlanner();
  if (o.monitor_enabled) {
    auto vehicle = [&](Json& j) {
      const auto snap = fc.snapshot();
      const Eigen::Vector3d p = frames.SimToWorld(snap.enu);
      j.Key("vehicle").BeginObject().Key("east_m").Value(p.x()).Key("north_m").Value(p.y()).Key("up_m").Value(p.z());
      j.Key("speed_mps").Value(snap.velocity.norm()).Key("landed").Value(snap.landed).EndObject();
    };
    run.StartMonitor(o.monitor, wf, vehicle, [&] { return camera.frames(); }, o.monitor_started);
  }

  // The mission: watch, approve (or reject) when the config says so, end on
  // landing, timeout or a stop request.
  const double t_start = clock.Now().seconds();
  double next_sample = t_start, next_track = 0;
  SimOperator op(o, fc);
  std::vector<std::pair<double, double>> rss;  // (mission s, MB)
  std::vector<Eigen::Vector2d> track;
  MissionRunner::LoopOptions lo;
  lo.snapshot_path = o.state_dir + "/map.tdmap";
  lo.snapshot_interval_s = o.snapshot_interval_s;
  lo.now = [&] { return clock.Now().seconds(); };
  lo.stop = o.stop;
  const std::string end = run.Loop(lo, [&](double now) -> std::optional<std::string> {
    const auto snap = fc.snapshot();
    if (now >= next_track) {
      track.push_back(frames.SimToWorld(snap.enu).head<2>());
      next_track = now + 1.0;
    }
    if (now >= next_sample) {
      rss.emplace_back(now - t_start, ResidentMegabytes());
      next_sample = now + o.resource_sample_s;
    }
    op.Watch(now, stage.published_phase() == planner::Phase::kHoldForApproval);
    if (snap.landed) return "landed";
    if (now - t_start > o.max_mission_s) return "timed_out";
    return std::nullopt;
  });
  const double mission_s = clock.Now().seconds() - t_start;
  const Status pipeline_status = run.Stop(done);
  const auto last = fc.snapshot();
  fc.Stop();
  bridge.Stop();
  TD_RETURN_IF_ERROR(pipeline.SaveMap(o.state_dir + "/map.tdmap"));

  // Outputs.
  const Eigen::Vector3d landing = frames.SimToWorld(last.enu);
  track.push_back(landing.head<2>());
  TD_RETURN_IF_ERROR(WriteMissionOutputs(o.out_dir, pipeline, wf, track,
                                         last.landed ? std::optional<Eigen::Vector2d>(landing.head<2>()) : std::nullopt));
  // Is the landing point truth-safe? The safe mask's cell under it.
  bool safe = false;
  {
    const int i = static_cast<int>(std::lround((landing.x() - mask.x0) / mask.spacing));
    const int jj = static_cast<int>(std::lround((landing.y() - mask.y0) / mask.spacing));
    safe = i >= 0 && jj >= 0 && i < mask.nx && jj < mask.ny && mask.at(i, jj) > 0;
  }
  Json j;
  j.BeginObject();
  j.Key("mode").Value(std::string("sim")).Key("end").Value(end);
  j.Key("landed").Value(last.landed).Key("timed_out").Value(end == "timed_out");
  j.Key("landing_east_m").Value(landing.x()).Key("landing_north_m").Value(landing.y());
  j.Key("landing_height_m").Value(landing.z() + job.world.origin.height_m);
  j.Key("landing_site_truth_safe").Value(last.landed && safe);
  j.Key("mission_s").Value(mission_s).Key("frames").Value(camera.frames());
  run.WriteCommonReport(j);
  j.Key("operator_rejections").Value(op.rejections());
  j.Key("resources").BeginObject().Key("rss_mb").BeginArray();
  for (const auto& [t, mb] : rss) j.BeginArray().Value(t).Value(mb).EndArray();
  j.EndArray().EndObject();
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  LOG(INFO) << "sim: " << (last.landed ? "landed" : end == "timed_out" ? "timed out" : "stopped") << " at E " << landing.x() << " N "
            << landing.y() << " (truth-safe: " << (last.landed && safe ? "yes" : "no") << ") after " << mission_s << " s, "
            << camera.frames() << " frames; wrote " << o.out_dir << "/report.json, map.png, truth/";
  return pipeline_status;
}

}  // namespace touchdown
