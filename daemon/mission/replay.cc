#include "daemon/mission/replay.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include <glog/logging.h>

#include "daemon/mission/landing_truth.h"
#include "daemon/mission/mission_support.h"
#include "daemon/mission/report.h"
#include "map/export.h"
#include "map/snapshot.h"
#include "sim/georaster.h"
#include "modules/common/stats.h"
#include "modules/common/files.h"

namespace touchdown {
namespace fs = std::filesystem;

Status ReplayOptions::Validate() const {
  if (sequence_dir.empty()) return Status::Error("replay needs a SEQDIR");
  if (out_dir.empty()) return Status::Error("replay needs --out DIR");
  TD_RETURN_IF_ERROR(InRange("state.snapshot_interval_s", snapshot_interval_s, 0, 86400));
  return pipeline.Validate();
}

namespace {

// Sampled RMFPP points against the truth DEM: |z - z_dem| over the camera's
// height above the DEM (the relative depth error of a nadir view).
struct DepthCheck {
  std::vector<std::pair<Eigen::Vector3f, double>> points;  // point, camera height of its reference
  uint64_t seen = 0;
};

}  // namespace

Status RunReplay(const ReplayOptions& o, const std::function<void(int, int)>& progress) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto seq_or = SequenceReader::Open(o.sequence_dir);
  if (!seq_or.ok()) return seq_or.status();
  const SequenceReader& seq = *seq_or;
  if (o.pipeline.poses == "truth" && !seq.has_truth()) {
    return Status::Error(o.sequence_dir + ": --poses truth needs truth/poses.tum");
  }
  TD_RETURN_IF_ERROR(CreateDirectories(o.out_dir));
  const LocalFrame frame(seq.origin());
  Pipeline pipeline(o.pipeline, seq.camera().camera, seq.camera().cam_from_body, seq.origin());
  DepthCheck check;
  pipeline.SetBatchObserver([&](const PointBatch& b) {
    const auto ref = pipeline.pose(b.reference_sequence);
    if (!ref) return;
    for (size_t i = 0; i < b.points.size(); i += 97) check.points.push_back({b.points[i].xyz, ref->t.z()});
    check.seen += b.points.size();
  });
  std::string snapshot;
  bool resumed = false;
  std::string quarantined;  // where a snapshot that could not be loaded went
  if (!o.state_dir.empty()) {
    TD_RETURN_IF_ERROR(CreateDirectories(o.state_dir));
    snapshot = o.state_dir + "/map.tdmap";
    if (fs::exists(snapshot)) {
      const Status s = pipeline.LoadMap(snapshot);
      if (s.ok()) {
        resumed = true;
        LOG(INFO) << "replay: continuing from " << snapshot << " (" << pipeline.elevation_map().block_count() << " blocks)";
      } else {
        auto moved = QuarantineSnapshot(snapshot, o.on_corrupt, s, "state: the previous map cannot be loaded");
        if (!moved.ok()) return moved.status();
        quarantined = *moved;
      }
    }
  }
  SequenceSource source(seq);
  const auto t0 = std::chrono::steady_clock::now();
  // The watcher: stop requests and periodic snapshots while the stages run.
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    auto next = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.snapshot_interval_s);
    while (!done.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      if (o.stop && o.stop->load()) pipeline.Stop();
      if (!snapshot.empty() && std::chrono::steady_clock::now() >= next) {
        const Status s = pipeline.SaveMap(snapshot);
        if (!s.ok()) LOG(WARNING) << "replay: snapshot failed: " << s.message();
        next += std::chrono::duration<double>(o.snapshot_interval_s);
      }
    }
  });
  const Status run = pipeline.Run(source, progress);
  done.store(true);
  watcher.join();
  if (!snapshot.empty()) TD_RETURN_IF_ERROR(pipeline.SaveMap(snapshot));
  TD_RETURN_IF_ERROR(run);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // Outputs.
  const map::ElevationMap& m = pipeline.elevation_map();
  const map::LandingScorer& scorer = pipeline.scorer();
  const auto poses = pipeline.poses();
  const auto times = pipeline.frame_times();
  std::vector<StampedPose> tum;
  std::vector<Eigen::Vector2d> track;
  for (const auto& [k, p] : poses) {
    tum.push_back({times.at(k), p});
    track.emplace_back(p.t.head<2>());
  }
  TD_RETURN_IF_ERROR(WriteTum(o.out_dir + "/poses.tum", tum));
  TD_RETURN_IF_ERROR(map::SaveSnapshot(o.out_dir + "/map.tdmap", m, seq.origin()));
  if (m.block_count() > 0) {
    auto rr = map::Rasterise(m, scorer, {});
    if (!rr.ok()) return rr.status();
    const map::MapRaster& raster = *rr;
    TD_RETURN_IF_ERROR(map::WriteMapGeoTiff(o.out_dir + "/map.tif", raster, frame));
    TD_RETURN_IF_ERROR(map::WriteMapPng(o.out_dir + "/map.png", raster, track));
  }
  TD_RETURN_IF_ERROR(map::WriteCandidatesJson(o.out_dir + "/candidates.json", m, scorer, frame));

  const auto stage_stats = pipeline.stats();
  const size_t frames = stage_stats[1].items;  // through the tracker (a stop can end the run early)
  Json j;
  j.BeginObject();
  j.Key("sequence").Value(o.sequence_dir).Key("poses").Value(o.pipeline.poses);
  j.Key("sequence_frames").Value(static_cast<int>(seq.frames().size()));
  j.Key("frames").Value(static_cast<int>(frames)).Key("frames_stamped").Value(static_cast<int>(poses.size()));
  j.Key("stopped_early").Value(o.stop && o.stop->load()).Key("resumed_from_snapshot").Value(resumed);
  if (!quarantined.empty()) j.Key("quarantined_snapshot").Value(quarantined);
  j.Key("wall_s").Value(wall_s).Key("fps").Value(wall_s > 0 ? frames / wall_s : NAN);
  WriteStageStats(j, pipeline);
  j.Key("blocks").Value(static_cast<int>(m.block_count())).Key("candidates").Value(static_cast<int>(scorer.candidate_count()));
  j.Key("points_inserted").Value(static_cast<double>(pipeline.points_inserted()));
  j.Key("target_detections").Value(pipeline.target_detections());
  j.Key("stamp_flags").BeginObject();
  for (const auto& [remark, n] : pipeline.stamp_flags()) j.Key(remark).Value(n);
  j.EndObject();
  if (seq.has_truth()) {
    // Motion: against the truth poses of the frames stamped.
    const auto truth = pipeline.truth_poses();
    double se = 0;
    int n = 0;
    for (const auto& [k, p] : poses) {
      const auto it = truth.find(k);
      if (it == truth.end()) continue;
      se += (p.t - it->second.t).squaredNorm();
      ++n;
    }
    j.Key("pos_rmse_m").Value(n ? std::sqrt(se / n) : NAN);
    // Depth: sampled points against the DEM (see DepthCheck).
    auto dem = sim::GeoRaster::Open(seq.TruthPath("dem.tif"));
    double depth_med = NAN;
    if (dem.ok() && dem->LoadAll().ok()) {
      std::vector<double> rel;
      for (const auto& [x, cam_z] : check.points) {
        const Eigen::Vector2d px = dem->info().PixelOfCrs(x.x(), x.y());
        const auto h = dem->SampleBilinear(px.x(), px.y());
        if (!h) continue;
        const double zt = *h - seq.origin().height_m;
        if (cam_z - zt < 1) continue;
        rel.push_back(std::abs(x.z() - zt) / (cam_z - zt));
      }
      if (!rel.empty()) depth_med = Median(std::move(rel));
    }
    j.Key("depth_median_rel_err").Value(depth_med);
    TD_RETURN_IF_ERROR(WriteLandingTruthMetrics(seq, m, scorer, o.pipeline.map, o.pipeline.landing, &j));
  }
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  LOG(INFO) << "replay: " << frames << " frames in " << wall_s << " s (" << frames / std::max(wall_s, 1e-9) << " frames/s), "
            << poses.size() << " stamped, " << scorer.candidate_count() << " candidates; wrote " << o.out_dir << "/report.json";
  return Status::Ok();
}

}  // namespace touchdown
