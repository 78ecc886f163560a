#include "daemon/sim_mission.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <thread>

#include <Eigen/Geometry>

#include "daemon/eval_landing.h"
#include "daemon/mission_support.h"
#include "daemon/report.h"
#include "daemon/world_config.h"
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
  if (out_dir.empty()) return Status::Error("sim.out_dir must not be empty");
  if (!(enable_agl_m >= 20 && enable_agl_m <= 500)) return Status::Error("sim.enable_agl_m must be in [20, 500]");
  if (!(clock_rate > 0 && clock_rate <= 100)) return Status::Error("sim.clock_rate must be in (0, 100]");
  if (!std::isfinite(auto_approve_s)) return Status::Error("sim.auto_approve_s must be finite (< 0: wait for an operator)");
  if (!std::isfinite(auto_reject_s)) return Status::Error("sim.auto_reject_s must be finite (< 0: off)");
  if (auto_approve_s >= 0 && auto_reject_s >= 0) return Status::Error("sim.auto_approve_s and sim.auto_reject_s: at most one may be >= 0");
  if (!(resource_sample_s > 0 && resource_sample_s <= 3600)) return Status::Error("sim.resource_sample_s must be in (0, 3600]");
  if (monitor_enabled) TD_RETURN_IF_ERROR(monitor.Validate());
  if (!(max_mission_s > 0)) return Status::Error("sim.max_mission_s must be > 0");
  TD_RETURN_IF_ERROR(pipeline.Validate().WithContext("pipeline"));
  return Status::Ok();
}

namespace {

// World ENU <-> the flight simulator's ENU (its origin is the start point).
struct Frames {
  const LocalFrame& world;
  const LocalFrame& sim;
  Eigen::Vector3d SimToWorld(const Eigen::Vector3d& p) const { return world.ToEnu(sim.ToGeodetic(p)); }
  Eigen::Vector3d WorldToSim(const Eigen::Vector3d& p) const { return sim.ToEnu(world.ToGeodetic(p)); }
};

// The camera of the simulated vehicle: each frame rendered from the vehicle's
// true pose at the frame time on the mission clock; GPS/INS samples between
// frames interpolated from the true poses, with the world's GPS/INS noise.
class SimCamera final : public FrameSource {
 public:
  SimCamera(const sim::RenderJob& job, const sim::World& world, const sim::FlightComputerSim& fc, Clock* clock, Frames frames,
            const std::atomic<bool>& done)
      : job_(job), renderer_(world, job.camera, job.image), fc_(fc), clock_(clock), frames_(frames), done_(done),
        body_from_cam_(sim::JobCamFromBody(job).Inverse()), rng_(job.world.seed + 17) {}

  double frame_interval_s() const override { return 1 / job_.frame_rate_hz; }
  StatusOr<std::optional<SourceItem>> Next() override {
    if (done_.load()) return std::optional<SourceItem>();
    const Timestamp due = start_ + static_cast<double>(k_) / job_.frame_rate_hz;
    if (!clock_->SleepUntil(due) || done_.load()) return std::optional<SourceItem>();
    const auto snap = fc_.snapshot();
    const double t = clock_->Now().seconds();
    const Rigid3d world_from_body = BodyPose(snap);
    SourceItem item;
    item.frame.sequence = k_.fetch_add(1);
    item.frame.timestamp = Timestamp::FromSeconds(t);
    const Rigid3d world_from_cam = world_from_body * body_from_cam_;
    item.frame.image = renderer_.Render(world_from_cam, t, job_.world.seed * 100003 + item.frame.sequence).image;
    item.truth_world_from_cam = world_from_cam;
    // GPS/INS at its rate since the last frame, between the two true poses.
    if (last_) {
      const double dt = 1 / job_.gpsins.rate_hz;
      for (double tg = std::max(last_t_ + dt, next_gps_); tg <= t; tg += dt) {
        const double a = (tg - last_t_) / std::max(1e-9, t - last_t_);
        Rigid3d p;
        p.t = (1 - a) * last_->t + a * world_from_body.t;
        p.R = Eigen::Quaterniond(last_->R).slerp(a, Eigen::Quaterniond(world_from_body.R)).toRotationMatrix();
        item.gps.push_back(Sample(tg, p, (world_from_body.t - last_->t) / std::max(1e-9, t - last_t_)));
        next_gps_ = tg + dt;
      }
    }
    last_ = world_from_body;
    last_t_ = t;
    return std::optional<SourceItem>(std::move(item));
  }
  bool live() const override { return true; }
  void SetStart(Timestamp t) { start_ = t; }
  int frames() const { return static_cast<int>(k_.load()); }

 private:
  Rigid3d BodyPose(const sim::FlightComputerSim::Snapshot& s) const {
    // The flight model's attitude is NED in its own frame; over a few km the
    // two tangent planes differ by hundredths of a degree (ignored).
    return Rigid3d(EnuFromNed() * NedFromBody(s.roll_rad, s.pitch_rad, s.yaw_rad), frames_.SimToWorld(s.enu));
  }
  // The simulator's GPS/INS model (sim::NoisyGpsIns) on the interpolated true state.
  GpsInsSample Sample(double t, const Rigid3d& wb, const Eigen::Vector3d& velocity) {
    sim::BodyState st;
    st.position = wb.t;
    st.velocity = velocity;
    st.world_from_body = wb;
    RollPitchYawFromNedFromBody(EnuFromNed().transpose() * wb.R, &st.roll, &st.pitch, &st.yaw);
    return sim::NoisyGpsIns(st, t, frames_.world, job_.gpsins, rng_, n01_);
  }

  const sim::RenderJob& job_;
  const sim::Renderer renderer_;
  const sim::FlightComputerSim& fc_;
  Clock* clock_;
  Frames frames_;
  const std::atomic<bool>& done_;
  Rigid3d body_from_cam_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n01_{0, 1};
  Timestamp start_;
  std::atomic<uint64_t> k_{0};
  std::optional<Rigid3d> last_;
  double last_t_ = 0, next_gps_ = -1e300;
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
  std::cerr << "sim: building the world from " << o.world_yaml << "\n";
  auto world_or = sim::World::Build(job.world);
  if (!world_or.ok()) return world_or.status();
  const sim::World& world = **world_or;
  const LocalFrame& wf = world.frame();
  // Truth products first (as in a sequence's truth/).
  const std::string wkt = wf.TmercWkt();
  TD_RETURN_IF_ERROR(sim::WriteGeoTiff(o.out_dir + "/truth/dem.tif", world.heights(), wkt, job.world.origin.height_m,
                                       "elevation [m]: ENU up + origin height"));
  sim::SafeMaskOptions mo = job.safe_mask;
  mo.threads = job.world.threads;
  const auto mask = sim::ComputeSafeMask(world.heights(), mo);
  TD_RETURN_IF_ERROR(sim::WriteGeoTiff(o.out_dir + "/truth/safe_mask.tif", mask, wkt, "safe landing site (1) per DESIGN §4"));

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
  const Frames frames{wf, sim_frame};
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
  std::vector<std::string> log;
  std::mutex log_mutex;
  stage.SetLogger([&](const std::string& s) {
    std::lock_guard lock(log_mutex);
    log.push_back(s);
    std::cerr << "planner: " << s << "\n";
  });
  TD_RETURN_IF_ERROR(stage.Open());

  std::atomic<bool> done{false};
  SimCamera camera(job, world, fc, &clock, frames, done);
  camera.SetStart(clock.Now() + 1.0);
  Status pipeline_status = Status::Ok();
  std::thread vision([&] { pipeline_status = pipeline.Run(camera); });
  std::atomic<bool> planner_stop{false};
  std::thread planning([&] { stage.Run(planner_stop); });

  // The monitor: status, candidates, the live map, operator actions into the planner.
  std::unique_ptr<Monitor> monitor;
  if (o.monitor_enabled) {
    auto vehicle = [&](Json& j) {
      const auto snap = fc.snapshot();
      const Eigen::Vector3d p = frames.SimToWorld(snap.enu);
      j.Key("vehicle").BeginObject().Key("east_m").Value(p.x()).Key("north_m").Value(p.y()).Key("up_m").Value(p.z());
      j.Key("speed_mps").Value(snap.velocity.norm()).Key("landed").Value(snap.landed).EndObject();
    };
    monitor = StartMonitor("sim", o.monitor, MissionMonitor("sim", pipeline, stage, wf, vehicle, [&] { return camera.frames(); }),
                           o.monitor_started);
  }

  // The mission: watch, approve when the config says so, end on landing,
  // timeout or a stop request; snapshots on the way.
  const double t_start = clock.Now().seconds();
  double hold_since = -1, next_snapshot = t_start + o.snapshot_interval_s, next_sample = t_start;
  bool approved = false, timed_out = false, rejected_this_hold = false;
  int rejections = 0;
  std::vector<std::pair<double, double>> rss;  // (mission s, MB)
  std::vector<Eigen::Vector2d> track;
  double next_track = 0;
  while (true) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const auto snap = fc.snapshot();
    const double now = clock.Now().seconds();
    if (now >= next_track) {
      track.push_back(frames.SimToWorld(snap.enu).head<2>());
      next_track = now + 1.0;
    }
    if (now >= next_sample) {
      rss.emplace_back(now - t_start, ResidentMegabytes());
      next_sample = now + o.resource_sample_s;
    }
    const bool holding = stage.published_phase() == planner::Phase::kHoldForApproval;
    if (!holding) rejected_this_hold = false;
    if (o.auto_reject_s >= 0 && holding && !rejected_this_hold) {
      if (hold_since < 0) hold_since = now;
      if (now - hold_since >= o.auto_reject_s) {
        fc.RelayOperator(link::OperatorCommand::kRejectSite);
        ++rejections;
        rejected_this_hold = true;
        hold_since = -1;
      }
    }
    if (o.auto_approve_s >= 0 && !approved && holding) {
      if (hold_since < 0) hold_since = now;
      if (now - hold_since >= o.auto_approve_s) {
        fc.RelayOperator(link::OperatorCommand::kApproveLanding);
        std::cerr << "sim: operator approval relayed (sim.auto_approve_s)\n";
        approved = true;
      }
    }
    if (now >= next_snapshot) {
      (void)pipeline.SaveMap(o.state_dir + "/map.tdmap");
      ReleaseFreeMemory();
      next_snapshot = now + o.snapshot_interval_s;
    }
    if (snap.landed) break;
    if (now - t_start > o.max_mission_s) {
      timed_out = true;
      break;
    }
    if (o.stop && o.stop->load()) break;
  }
  const double mission_s = clock.Now().seconds() - t_start;
  if (monitor) monitor->Stop();
  done.store(true);
  pipeline.Stop();
  vision.join();
  planner_stop.store(true);
  planning.join();
  const auto last = fc.snapshot();
  fc.Stop();
  bridge.Stop();
  TD_RETURN_IF_ERROR(pipeline.SaveMap(o.state_dir + "/map.tdmap"));

  // Outputs.
  const Eigen::Vector3d landing = frames.SimToWorld(last.enu);
  track.push_back(landing.head<2>());
  TD_RETURN_IF_ERROR(WriteMissionOutputs(o.out_dir, pipeline, wf, track,
                                         last.landed ? std::optional<Eigen::Vector2d>(landing.head<2>()) : std::nullopt));
  const map::LandingScorer& scorer = pipeline.scorer();
  // Is the landing point truth-safe? The safe mask's cell under it.
  bool safe = false;
  {
    const int i = static_cast<int>(std::lround((landing.x() - mask.x0) / mask.spacing));
    const int jj = static_cast<int>(std::lround((landing.y() - mask.y0) / mask.spacing));
    safe = i >= 0 && jj >= 0 && i < mask.nx && jj < mask.ny && mask.at(i, jj) > 0;
  }
  Json j;
  j.BeginObject();
  j.Key("landed").Value(last.landed).Key("timed_out").Value(timed_out);
  j.Key("landing_east_m").Value(landing.x()).Key("landing_north_m").Value(landing.y());
  j.Key("landing_height_m").Value(landing.z() + job.world.origin.height_m);
  j.Key("landing_site_truth_safe").Value(last.landed && safe);
  j.Key("mission_s").Value(mission_s).Key("frames").Value(camera.frames());
  j.Key("final_phase").Value(planner::PhaseName(stage.phase()));
  j.Key("candidates").Value(static_cast<int>(scorer.candidate_count()));
  j.Key("waypoints_sent").Value(static_cast<double>(stage.counters().waypoints_sent));
  j.Key("envelope_blocked").Value(static_cast<double>(stage.counters().envelope_blocked));
  WriteStageStats(j, pipeline);
  j.Key("operator_rejections").Value(rejections);
  j.Key("resources").BeginObject().Key("rss_mb").BeginArray();
  for (const auto& [t, mb] : rss) j.BeginArray().Value(t).Value(mb).EndArray();
  j.EndArray().EndObject();
  j.Key("planner_log").BeginArray();
  for (const auto& l : log) j.Value(l);
  j.EndArray();
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  std::cerr << "sim: " << (last.landed ? "landed" : timed_out ? "timed out" : "stopped") << " at E " << landing.x() << " N "
            << landing.y() << " (truth-safe: " << (last.landed && safe ? "yes" : "no") << ") after " << mission_s
            << " s, " << camera.frames() << " frames; wrote " << o.out_dir << "/report.json, map.png, truth/\n";
  return pipeline_status;
}

}  // namespace touchdown
