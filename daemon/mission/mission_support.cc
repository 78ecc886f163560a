#include "daemon/mission/mission_support.h"

#include <filesystem>

#include <ctime>
#include <future>

#include <malloc.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>

#include <glog/logging.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "map/export.h"
#include "modules/capture/sequence.h"

namespace touchdown {

std::vector<planner::Candidate> MapCandidates::Candidates() const {
  std::unique_lock lock(p_.map_mutex(), std::try_to_lock);
  if (!lock.owns_lock()) {
    ++deferred_;
    std::lock_guard last(last_mutex_);
    return last_;
  }
  std::vector<planner::Candidate> out;
  for (const auto& c : p_.scorer().Candidates()) {
    const map::SiteQuality* q = p_.scorer().Quality(c.key);
    if (!q) continue;
    planner::Candidate pc;
    pc.id = (static_cast<uint64_t>(static_cast<uint32_t>(c.key.x)) << 32) | static_cast<uint32_t>(c.key.y);
    pc.en = p_.elevation_map().BlockCentre(c.key);
    pc.ground_z_m = q->elevation_m;
    pc.score = c.score;
    pc.resolved = q->resolved;
    pc.obstacle_resolved_m = q->obstacle_resolved_m;
    pc.obstacle_kernel_m = q->obstacle_kernel_m;
    pc.obstacle_unresolved_fraction = q->obstacle_unresolved_fraction;
    out.push_back(pc);
  }
  std::lock_guard last(last_mutex_);
  last_ = out;
  return out;
}

void WriteAlignment(Json& j, const map::AlignmentCounters& a) {
  j.Key("alignment").BeginObject().Key("aligned").Value(static_cast<double>(a.aligned));
  j.Key("too_little_overlap").Value(static_cast<double>(a.too_little_overlap)).Key("refused").Value(static_cast<double>(a.refused));
  j.Key("mean_abs_offset_m").Value(a.aligned ? a.sum_abs_offset_m / static_cast<double>(a.aligned) : 0.0);
  j.Key("max_abs_offset_m").Value(a.max_abs_offset_m).Key("max_tilt_deg").Value(a.max_tilt_deg);
  j.Key("tilt_sigma_deg").Value(a.tilt_sigma_used_deg).EndObject();
}

void WriteStageStats(Json& j, const Pipeline& pipeline) {
  j.Key("stages").BeginObject();
  for (const StageStats& s : pipeline.stats()) {
    j.Key(s.name).BeginObject().Key("items").Value(static_cast<double>(s.items)).Key("ms").Value(s.mean_ms());
    j.Key("drops").Value(static_cast<double>(s.drops)).Key("errors").Value(static_cast<double>(s.errors));
    j.Key("max_ms").Value(s.max_ms).Key("max_queue").Value(static_cast<double>(s.max_queue)).Key("queue").Value(static_cast<double>(s.queue));
    if (!s.last_error.empty()) j.Key("last_error").Value(s.last_error);
    j.EndObject();
  }
  j.EndObject();
  j.Key("frames_skipped").BeginObject();  // before tracking, by cause
  for (const auto& [cause, n] : pipeline.frames_skipped()) j.Key(cause).Value(n);
  j.EndObject();
  j.Key("depth_frames_refused").Value(pipeline.depth_frames_refused());
  j.Key("depth_references_retired_on_refusal").Value(pipeline.depth_references_retired_on_refusal());
  j.Key("depth_restarts_on_refusal").Value(pipeline.depth_restarts_on_refusal());
  const Pipeline::PoseRefinementStats pr = pipeline.pose_refinement();
  j.Key("pose_refinement").BeginObject().Key("tried").Value(pr.tried).Key("refined").Value(pr.refined);
  j.Key("kept_stamp").Value(pr.tried - pr.refined).Key("mean_ms").Value(pr.mean_ms).EndObject();
  const Pipeline::ChainStats ch = pipeline.chain();
  j.Key("chain").BeginObject().Key("fitted").Value(ch.fitted).Key("predicted").Value(ch.predicted);
  j.Key("followed_imu").Value(ch.followed).EndObject();
  if (const Pipeline::ImuStats imu = pipeline.imu(); imu.used || imu.rejected > 0) {
    j.Key("imu").BeginObject().Key("samples").Value(static_cast<double>(imu.accepted)).Key("rejected").Value(static_cast<double>(imu.rejected));
    j.Key("pairs_linked").Value(static_cast<double>(imu.linked)).Key("pairs_gap").Value(static_cast<double>(imu.gaps)).Key("pairs_disagreed").Value(static_cast<double>(imu.disagreed));
    j.Key("pairs_probation").Value(static_cast<double>(imu.probation)).EndObject();
  }
  if (const Pipeline::TimeOffsetStats to = pipeline.time_offset(); to.estimated) {
    j.Key("time_offset").BeginObject().Key("offset_s").Value(to.offset_s).Key("sigma_s").Value(to.sigma_s);
    j.Key("held_at_prior").Value(to.held_at_prior).EndObject();
  }
  WriteAlignment(j, pipeline.alignment());
}

StatusOr<std::string> QuarantineSnapshot(const std::string& path, const std::string& policy, const Status& load_error,
                                         const std::string& context) {
  if (policy != "quarantine") return load_error.WithContext(context + " (state.on_corrupt: refuse; move it away to start afresh)");
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  std::string moved = path + ".corrupt-" + stamp;
  for (int k = 1; std::filesystem::exists(moved); ++k) moved = path + ".corrupt-" + stamp + "-" + std::to_string(k);
  std::error_code ec;
  std::filesystem::rename(path, moved, ec);
  if (ec) return load_error.WithContext(context + " (and it cannot be moved aside: " + ec.message() + ")");
  LOG(ERROR) << context << ": " << load_error.message() << "; quarantined as " << moved << ", starting with an empty map";
  return moved;
}

Status ValidateOnCorrupt(const std::string& policy) {
  if (policy == "quarantine" || policy == "refuse") return Status::Ok();
  return Status::Error("state.on_corrupt must be quarantine|refuse, got '" + policy + "'");
}

void ReleaseFreeMemory() {
#ifdef __GLIBC__
  malloc_trim(0);
#endif
}

double ResidentMegabytes() {
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  if (!(statm >> pages_total >> pages_resident)) return NAN;
  return static_cast<double>(pages_resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0);
}

std::vector<uint8_t> CameraViewJpeg(const Pipeline::CameraView& v) {
  cv::Mat grey = v.image;
  if (grey.depth() == CV_16U) grey.convertTo(grey, CV_8U, 1.0 / 257);
  cv::Mat bgr;
  if (grey.channels() == 1) cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  else bgr = grey.clone();
  const double scale = bgr.cols > 640 ? 640.0 / bgr.cols : 1.0;
  if (scale < 1) cv::resize(bgr, bgr, {}, scale, scale, cv::INTER_AREA);
  for (const Eigen::Vector2f& f : v.features) {
    cv::circle(bgr, cv::Point(static_cast<int>(f.x() * scale), static_cast<int>(f.y() * scale)), 3, cv::Scalar(0, 230, 0), 1, cv::LINE_AA);
  }
  cv::putText(bgr, "frame " + std::to_string(v.sequence) + ", " + std::to_string(v.features.size()) + " tracks", {8, 20},
              cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 230, 255), 1, cv::LINE_AA);
  std::vector<uint8_t> jpg;
  cv::imencode(".jpg", bgr, jpg, {cv::IMWRITE_JPEG_QUALITY, 80});
  return jpg;
}

MonitorProvider MissionMonitor(const std::string& mode, Pipeline& pipeline, PlannerStage& stage, const LocalFrame& world,
                               std::function<void(Json&)> vehicle, std::function<int()> frames) {
  MonitorProvider mp;
  mp.status_json = [&pipeline, &stage, mode, vehicle, frames] {
    Json j;
    j.BeginObject().Key("mode").Value(mode);
    j.Key("phase").Value(planner::PhaseName(stage.published_phase()));
    vehicle(j);
    j.Key("frames").Value(frames());
    {
      std::lock_guard lock(pipeline.map_mutex());
      j.Key("candidates").Value(static_cast<int>(pipeline.scorer().candidate_count()));
      j.Key("blocks").Value(static_cast<int>(pipeline.elevation_map().block_count()));
    }
    WriteStageStats(j, pipeline);
    j.EndObject();
    return j.str();
  };
  mp.candidates_json = [&pipeline, &world] {
    std::lock_guard lock(pipeline.map_mutex());
    return map::CandidatesJson(pipeline.elevation_map(), pipeline.scorer(), world);
  };
  auto cache = std::make_shared<std::pair<double, std::vector<uint8_t>>>(-1e300, std::vector<uint8_t>());
  mp.map_png = [&pipeline, cache] {
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    if (now - cache->first > 2.0) {  // rasterising the whole map is not free: at most every 2 s
      StatusOr<map::MapRaster> raster = Status::Error("");
      {
        // Only the copy under the map's lock; drawing and PNG encoding (the
        // slow part) outside it, so a monitor client never holds up the
        // mapping stage or the planner's candidate queries.
        map::ExportOptions eo;
        eo.overviews = false;  // a PNG: the grid only
        std::lock_guard lock(pipeline.map_mutex());
        raster = map::Rasterise(pipeline.elevation_map(), pipeline.scorer(), eo);
      }
      // The camera track (the stamps the map used), its end the vehicle's marker.
      std::vector<Eigen::Vector2d> track;
      for (const auto& [k, pose] : pipeline.poses()) track.emplace_back(pose.t.x(), pose.t.y());
      cache->second = raster.ok() ? map::MapPngBytes(*raster, track) : std::vector<uint8_t>();
      cache->first = now;
    }
    return cache->second;
  };
  auto frame_cache = std::make_shared<std::pair<double, std::vector<uint8_t>>>(-1e300, std::vector<uint8_t>());
  mp.camera_jpeg = [&pipeline, frame_cache] {
    const double now = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    if (now - frame_cache->first > 0.5) {  // at most two encodings a second, whoever asks
      frame_cache->first = now;
      const std::optional<Pipeline::CameraView> v = pipeline.camera_view();
      if (v && !v->image.empty()) frame_cache->second = CameraViewJpeg(*v);
    }
    return frame_cache->second;
  };
  mp.operator_command = [&stage](const std::string& c) {
    const link::OperatorCommand cmd = c == "approve"  ? link::OperatorCommand::kApproveLanding
                                      : c == "reject" ? link::OperatorCommand::kRejectSite
                                      : c == "abort"  ? link::OperatorCommand::kAbort
                                                      : link::OperatorCommand::kResumeSearch;
    // 200 only when the planner took it; 409 when its phase does not accept
    // it (or it did not answer within 2 s: not running).
    auto outcome = stage.InjectOperator(cmd);
    if (outcome.wait_for(std::chrono::seconds(2)) != std::future_status::ready) {
      return Status::Error("the planner did not take '" + c + "' (not running)");
    }
    planner::Planner::OperatorOutcome got;
    try {
      got = outcome.get();
    } catch (const std::future_error&) {  // the stage stopped with the command queued
      return Status::Error("the planner did not take '" + c + "' (stopping)");
    }
    if (got != planner::Planner::OperatorOutcome::kTaken) {
      return Status::Error("'" + c + "' is not accepted in phase " + planner::PhaseName(stage.published_phase()));
    }
    return Status::Ok();
  };
  return mp;
}

std::unique_ptr<Monitor> StartMonitor(const std::string& who, const MonitorOptions& options, MonitorProvider provider,
                                      const std::function<void(int)>& started) {
  auto monitor = std::make_unique<Monitor>(options, std::move(provider));
  if (const Status s = monitor->Start(); !s.ok()) {
    LOG(WARNING) << who << ": " << s.message() << " (running without the monitor)";
    return nullptr;
  }
  LOG(INFO) << who << ": monitor on http://" << options.bind << ":" << monitor->port() << "/";
  if (started) started(monitor->port());
  return monitor;
}

Status WriteMissionOutputs(const std::string& out_dir, const Pipeline& pipeline, const LocalFrame& world,
                           const std::vector<Eigen::Vector2d>& track, const std::optional<Eigen::Vector2d>& mark) {
  const map::ElevationMap& m = pipeline.elevation_map();
  const map::LandingScorer& scorer = pipeline.scorer();
  if (m.block_count() > 0) {
    auto rr = map::Rasterise(m, scorer, {});
    if (!rr.ok()) return rr.status();
    const map::MapRaster& raster = *rr;
    TD_RETURN_IF_ERROR(map::WriteMapGeoTiff(out_dir + "/map.tif", raster, world));
    TD_RETURN_IF_ERROR(map::WriteMapPng(out_dir + "/map.png", raster, track, mark));
  }
  TD_RETURN_IF_ERROR(map::WriteCandidatesJson(out_dir + "/candidates.json", m, scorer, world));
  std::vector<StampedPose> tum;
  const auto times = pipeline.frame_times();
  for (const auto& [k, p] : pipeline.poses()) tum.push_back({times.at(k), p});
  return WriteTum(out_dir + "/poses.tum", tum);
}

}  // namespace touchdown
