#include "daemon/pipeline/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <exception>
#include <thread>
#include <variant>

#include <glog/logging.h>
#include <opencv2/core.hpp>

#include "modules/capture/undistort.h"
#include "modules/common/bounded_queue.h"
#include "modules/depth/reference_plane.h"
#include "map/snapshot.h"
#include "modules/stamping/stamper.h"

namespace touchdown {
namespace {

using SteadyClock = std::chrono::steady_clock;

// OpenCV builds the operator singletons behind its matrix expressions
// (cv::Mat::zeros / ones / eye, scaled sums, products) lazily with
// double-checked locking and no atomics: the first stage thread to use one
// constructs it while another may read it. Built here, before the stage
// threads start, every thread sees them constructed (TSan saw the race in
// PipelineTest: the tracker's Mat::zeros against a new RMFPP reference's).
void WarmOpenCvExpressionSingletons() {
  const cv::Mat a = cv::Mat::zeros(2, 2, CV_32F), b = cv::Mat::ones(2, 2, CV_32F), e = cv::Mat::eye(2, 2, CV_32F);
  cv::Mat c;
  c = a + b;
  c = a - b;
  c = a * 2.0;
  c = 2.0 * a + b;
  c = a.mul(b);
  c = a * e;
  c = a.t();
  c = -a;
  c = a / 2.0;
  c = a > b;
  c = cv::abs(a - b);
  (void)c;
}

double MsSince(SteadyClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(SteadyClock::now() - t0).count();
}

struct Stamped {
  std::shared_ptr<const Frame> frame;
  Rigid3d world_from_cam;
};

struct TargetHit {
  Eigen::Vector2d xy;
  float quality;
};

using MapItem = std::variant<std::shared_ptr<const Stamped>, TargetHit>;

// GPS/INS as it arrives (the vehicle-state repository): appended by the
// capture thread, read in order by the stamping thread.
class GpsRepository {
 public:
  void Append(const std::vector<GpsInsSample>& s, const std::vector<ImuSample>& imu) {
    std::lock_guard lock(mutex_);
    samples_.insert(samples_.end(), s.begin(), s.end());
    imu_.insert(imu_.end(), imu.begin(), imu.end());
  }
  // The samples appended since the last call (one consumer: the stamping thread).
  std::vector<GpsInsSample> Take() {
    std::lock_guard lock(mutex_);
    std::vector<GpsInsSample> out;
    out.swap(samples_);
    return out;
  }
  std::vector<ImuSample> TakeImu() {
    std::lock_guard lock(mutex_);
    std::vector<ImuSample> out;
    out.swap(imu_);
    return out;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<GpsInsSample> samples_;
  std::vector<ImuSample> imu_;
};

}  // namespace

Status PipelineOptions::Validate() const {
  static const char* kPoses[] = {"truth", "gpsins", "iekf", "analytic", "window"};
  if (std::find(std::begin(kPoses), std::end(kPoses), poses) == std::end(kPoses)) {
    return Status::Error("poses must be truth|gpsins|iekf|analytic|window, got '" + poses + "'");
  }
  TD_RETURN_IF_ERROR(frame_gate.Validate());
  TD_RETURN_IF_ERROR(tracker.Validate());
  TD_RETURN_IF_ERROR(Stamping().Validate());
  TD_RETURN_IF_ERROR(depth.Validate());
  TD_RETURN_IF_ERROR(map.Validate());
  TD_RETURN_IF_ERROR(align.Validate());
  TD_RETURN_IF_ERROR(landing.Validate());
  TD_RETURN_IF_ERROR(detector.Validate());
  if (detect_every < 0) return Status::Error("detect_every must be >= 0" + Got(detect_every));
  if (max_waiting_frames < 1 || max_waiting_frames > 10000) {
    return Status::Error("max_waiting_frames must be in [1, 10000]" + Got(max_waiting_frames));
  }
  if (frame_queue < 1 || frame_queue > 1000) return Status::Error("frame_queue must be in [1, 1000]" + Got(frame_queue));
  if (stage_queue < 1 || stage_queue > 1000) return Status::Error("stage_queue must be in [1, 1000]" + Got(stage_queue));
  return Status::Ok();
}

stamping::StamperOptions PipelineOptions::Stamping() const {
  stamping::StamperOptions s;
  s.method = poses == "truth" ? "window" : poses;  // truth: no stamper runs; its options are still validated
  s.iekf = iekf;
  s.analytic = analytic;
  s.window = window;
  return s;
}

// Everything that lives only while Run() runs: queues, stage state, threads.
struct Pipeline::Impl {
  Pipeline& p;
  FrameSource& source;
  std::function<void(int, int)> progress;
  BoundedQueue<std::shared_ptr<const SourceItem>> frames;
  BoundedQueue<std::shared_ptr<const Stamped>> detect;
  BoundedQueue<MapItem> to_map;
  GpsRepository gps;
  std::atomic<bool> source_done{false};
  std::atomic<double> ground_z{NAN};
  Status source_status = Status::Ok();
  int mapped = 0;

  Impl(Pipeline& pipeline, FrameSource& src, std::function<void(int, int)> prog)
      : p(pipeline),
        source(src),
        progress(std::move(prog)),
        frames(static_cast<size_t>(pipeline.o_.frame_queue), src.live() ? Overflow::kDropOldest : Overflow::kBlock),
        detect(2, Overflow::kDropOldest),
        to_map(static_cast<size_t>(pipeline.o_.stage_queue), Overflow::kBlock) {}

  // Stage bookkeeping: time one unit of work, count errors, never throw.
  template <typename F>
  void Work(int stage, size_t queue_depth, F&& f) {
    const auto t0 = SteadyClock::now();
    std::string error;
    try {
      const Status s = f();
      if (!s.ok()) error = s.message();
    } catch (const std::exception& e) {
      error = std::string("exception: ") + e.what();
    } catch (...) {
      error = "unknown exception";
    }
    const double ms = MsSince(t0);
    std::lock_guard lock(p.stats_mutex_);
    StageStats& s = p.stats_[static_cast<size_t>(stage)];
    ++s.items;
    s.total_ms += ms;
    s.max_ms = std::max(s.max_ms, ms);
    s.max_queue = std::max(s.max_queue, queue_depth);
    s.queue = queue_depth;
    if (!error.empty()) {
      ++s.errors;
      if (s.last_error.empty() || s.errors % 100 == 1) LOG(WARNING) << s.name << ": " << error;
      s.last_error = error;
    }
  }

  void Capture() {
    int64_t pushed = 0;
    while (!p.stop_.load()) {
      std::shared_ptr<const SourceItem> out;
      bool end = false;
      Work(0, 0, [&] {
        auto item = source.Next();
        if (!item.ok()) {
          source_status = item.status();
          end = true;
          return Status::Ok();  // the run's status, not a stage error
        }
        if (!item->has_value()) {
          end = true;
          return Status::Ok();
        }
        gps.Append((*item)->gps, (*item)->imu);  // a skipped frame's GPS/INS and IMU still count
        const SourceItem& it = **item;
        std::string cause, why;
        if (!it.unreadable.empty()) {
          cause = "unreadable";
          why = it.unreadable;
        } else if (const Status v = ValidateMonoImage(it.frame.image); !v.ok()) {
          cause = it.frame.image.empty() ? "unreadable" : "wrong format";
          why = v.message();
        } else if (it.frame.image.cols != p.camera_.width() || it.frame.image.rows != p.camera_.height()) {
          cause = "wrong size";
          why = ValidateMonoImage(it.frame.image, p.camera_.width(), p.camera_.height()).message();
        } else if (const capture::FrameFault f = capture::CheckFrame(it.frame.image, p.o_.frame_gate);
                   f != capture::FrameFault::kNone) {
          cause = capture::FrameFaultName(f);
          why = cause;
        }
        if (!cause.empty()) {
          // Skipped before tracking: it costs this frame and nothing else.
          std::lock_guard lock(p.results_mutex_);
          const int n = ++p.skipped_[cause];
          if (n == 1 || n % 100 == 0) {
            LOG(WARNING) << "capture: frame " << it.frame.sequence << " skipped (" << why << "); " << n << " so far for "
                         << cause;
          }
          return Status::Ok();
        }
        out = std::make_shared<const SourceItem>(std::move(**item));
        return Status::Ok();
      });
      if (end) break;
      if (out) {
        frames.Push(std::move(out));  // outside the timing: a full queue is back-pressure, not work
        ++pushed;
        p.queued_frames_.store(pushed - static_cast<int64_t>(frames.dropped()));
      }
    }
    source_done.store(true);
    frames.Shutdown();
  }

  // Stamped frames wait here until the stage's timed work is done.
  std::vector<std::shared_ptr<const Stamped>> outbox;
  void Emit(const std::shared_ptr<const Frame>& f, const Rigid3d& pose, std::optional<Rigid3d> truth,
            const std::string& remark = "ok") {
    {
      std::lock_guard lock(p.results_mutex_);
      if (remark != "ok" && remark.rfind("GPS/INS only (first", 0) != 0) ++p.flags_[remark];
      p.poses_[f->sequence] = pose;
      p.times_[f->sequence] = f->timestamp;
      if (truth) p.truth_[f->sequence] = *truth;
    }
    outbox.push_back(std::make_shared<const Stamped>(Stamped{f, pose}));
  }
  void SendOutbox() {
    for (auto& s : outbox) {
      if (p.o_.detect_every > 0 && s->frame->sequence % static_cast<uint64_t>(p.o_.detect_every) == 0) detect.Push(s);
      to_map.Push(std::move(s));
    }
    outbox.clear();
  }

  // Tracking and stamping, one frame at a time on one thread, through the
  // same StampingDriver as `eval motion`: a frame waits until the GPS/INS
  // reaches the method's lookahead past it, then the stamp's prediction
  // (from the frames before it) starts the tracker's search, and the tracks
  // go to the stamper. Both are timed as their own stages.
  struct Held {
    std::shared_ptr<const Frame> frame;
    std::optional<Rigid3d> truth;
  };
  void TrackAndStamp() {
    const PipelineOptions& o = p.o_;
    const LocalFrame world(p.origin_);
    const bool truth = o.poses == "truth";
    std::unique_ptr<stamping::Stamper> stamper;
    if (!truth) {
      auto s = stamping::MakeStamper(o.Stamping(), p.camera_, p.cam_from_body_, world);
      if (!s.ok()) {  // Validate() ran: not reached
        source_status = s.status();
        detect.Shutdown();
        return;
      }
      stamper = std::move(*s);
    }
    std::optional<stamping::StampingDriver> driver;
    if (stamper) driver.emplace(*stamper, source.frame_interval_s());
    tracking::FeatureTracker tracker(o.tracker, p.camera_);
    std::deque<std::shared_ptr<const SourceItem>> pending;  // waiting for GPS/INS past their time
    std::map<uint64_t, Held> held;  // tracked; the stamper has not made their stamp final yet
    auto take = [&](const std::vector<stamping::StampResult>& results) -> Status {
      Status first = Status::Ok();
      if (stamper) {
        p.chain_fitted_ = stamper->chain_fitted();
        p.chain_followed_ = stamper->chain_followed();
        p.chain_predicted_ = stamper->chain_predicted();
        if (const auto c = stamper->imu_counters(); c && c->accepted + c->rejected > 0) {
          std::lock_guard lock(p.stats_mutex_);
          p.imu_stats_ = {c->accepted > 0, c->accepted, c->rejected, c->linked, c->gaps, c->disagreed, c->probation};
        }
        if (const auto to = stamper->time_offset()) {
          p.time_offset_s_ = to->offset_s;
          p.time_offset_sigma_s_ = to->sigma_s;
          p.time_offset_state_ = to->held_at_prior ? 2 : 1;
        }
      }
      for (const auto& r : results) {
        const auto it = held.find(r.frame_index);
        if (it == held.end()) continue;
        const Held h = it->second;
        held.erase(it);
        if (r.ok) {
          Emit(h.frame, r.world_from_cam, h.truth, r.status);
        } else if (r.outside_gps) {
          // Before the first GPS/INS sample, or a run's last frames after the last: never stampable; dropped, not an error.
          std::lock_guard lock(p.stats_mutex_);
          ++p.stats_[2].drops;
        } else if (first.ok()) {
          first = Status::Error("frame " + std::to_string(r.frame_index) + ": " + r.status);
        }
      }
      return first;
    };
    auto process = [&](const std::shared_ptr<const SourceItem>& item) {
      const Frame& f = item->frame;
      const double t = f.timestamp.seconds();
      const tracking::FeatureTracker::Predictor predict = driver ? driver->BeginFrame(t) : tracking::FeatureTracker::Predictor();
      std::optional<tracking::TrackedFrame> tracks;
      Work(1, frames.size() + pending.size() + 1, [&]() -> Status {
        auto tf = tracker.Track(f.image, f.timestamp, predict);
        if (!tf.ok()) {
          tracker.Reset();
          return tf.status();
        }
        tf->frame_index = f.sequence;
        tracks = std::move(*tf);
        return Status::Ok();
      });
      if (!tracks) return;  // a frame the tracker could not use is not stamped
      {
        CameraView v;
        v.sequence = f.sequence;
        v.image = f.image;
        v.features.reserve(tracks->features.size());
        for (const auto& ft : tracks->features) v.features.emplace_back(ft.px.cast<float>());
        std::lock_guard lock(p.view_mutex_);
        p.view_ = std::move(v);
      }
      Work(2, frames.size() + pending.size(), [&]() -> Status {
        auto frame = std::make_shared<const Frame>(f);
        if (truth) {
          if (!item->truth_world_from_cam) return Status::Error("frame " + std::to_string(f.sequence) + ": no truth pose (poses: truth)");
          Emit(frame, *item->truth_world_from_cam, item->truth_world_from_cam);
          return Status::Ok();
        }
        held[f.sequence] = Held{frame, item->truth_world_from_cam};
        return take(driver->AddFrame(*tracks));
      });
      VLOG(1) << "frame " << f.sequence << " t " << t << " s: " << tracks->features.size() << " tracks (" << tracks->tracked
              << " kept, " << tracks->detected << " new), " << outbox.size() << " stamps final, " << held.size() << " held";
      SendOutbox();
    };
    auto ready = [&](const SourceItem& head) {
      if (!driver) return true;
      const bool done = source_done.load();  // read first: every sample is in the repository once it is set
      for (const auto& s : gps.Take()) driver->AddGpsIns(s);
      for (const auto& s : gps.TakeImu()) driver->AddImu(s);
      return done || driver->Ready(head.frame.timestamp.seconds());
    };
    while (auto item = frames.Pop()) {
      ++p.taken_frames_;
      pending.push_back(*item);
      if (static_cast<int>(pending.size()) > o.max_waiting_frames && !ready(*pending.front())) {
        std::lock_guard lock(p.results_mutex_);
        const int n = ++p.skipped_["no GPS/INS"];
        if (n == 1 || n % 100 == 0) {
          LOG(WARNING) << "stamping: no GPS/INS reaches past frame " << pending.front()->frame.sequence << "; dropped ("
                       << n << " so far), " << pending.size() - 1 << " waiting";
        }
        pending.pop_front();
      }
      // Stamp what the GPS/INS now covers (everything once the source has ended).
      while (!pending.empty() && ready(*pending.front())) {
        const auto next = pending.front();
        pending.pop_front();
        process(next);
      }
    }
    if (driver) {
      for (const auto& s : gps.Take()) driver->AddGpsIns(s);  // the source has ended: all of it
      for (const auto& s : gps.TakeImu()) driver->AddImu(s);
    }
    while (!pending.empty()) {
      const auto next = pending.front();
      pending.pop_front();
      process(next);
    }
    if (driver) {
      Work(2, 0, [&] { return take(driver->Flush()); });
      SendOutbox();
    }
    detect.Shutdown();
  }

  void Detect() {
    const detection::TargetDetector detector(p.o_.detector);
    while (auto s = detect.Pop()) {
      const double gz = ground_z.load();
      if (!std::isfinite(gz)) continue;  // no ground height yet to rectify with
      std::optional<TargetHit> hit;
      Work(4, detect.size() + 1, [&]() -> Status {
        const detection::GroundStamp stamp{p.camera_, (*s)->world_from_cam, gz};
        auto d = detector.Detect((*s)->frame->image, &stamp);
        if (!d.ok()) return d.status();
        if (!d->found) return Status::Ok();
        // The board centre: its pixel's ray meets the ground plane.
        const Eigen::Vector3d c = (*s)->world_from_cam.t;
        const Eigen::Vector3d dir = (*s)->world_from_cam.R * p.camera_.Unproject(d->px);
        if (dir.z() > -1e-6) return Status::Ok();
        const double k = (gz - c.z()) / dir.z();
        hit = TargetHit{(c + k * dir).head<2>(), static_cast<float>(d->quality)};
        p.targets_.fetch_add(1);
        return Status::Ok();
      });
      if (hit) to_map.Push(*hit);
    }
  }

  void Map() {
    const PipelineOptions& o = p.o_;
    depth::DepthMapper mapper(p.camera_.K(), p.camera_.width(), p.camera_.height(), o.depth);
    // The first reference plane: a plane sweep of the first frame against one
    // a quarter of a reference later (as eval depth/landing do).
    const size_t sweep_at = static_cast<size_t>(std::max(1, o.depth.max_frames_per_reference / 4));
    std::vector<std::shared_ptr<const Stamped>> first;
    std::vector<cv::Mat> first_und;
    bool started = false;
    const int total = static_cast<int>(source.size_hint());
    auto insert = [&](std::vector<PointBatch> batches, double now) -> Status {
      for (PointBatch& b : batches) {
        std::lock_guard lock(p.map_mutex_);
        const map::Alignment al = map::FitAlignment(*p.map_, b, o.align);
        double tilt_sigma_deg = 0;
        {
          std::lock_guard rl(p.results_mutex_);
          p.alignment_.Count(al);
          // The references' tilt error as the batches were found against the map: the slope sigma's pose term.
          tilt_sigma_deg = p.alignment_.tilt_sigma_used_deg = p.alignment_.tilt_sigma_deg(o.align);
        }
        p.scorer_->SetPoseTiltSigma(tilt_sigma_deg);  // may rescore the map: under the map's lock only
        if (al.outcome == map::Alignment::Outcome::kRefused) {
          LOG(WARNING) << "map: batch of reference " << b.reference_sequence << " refused: " << al.why;
          continue;
        }
        map::ApplyAlignment(al, &b);
        VLOG(1) << "map: batch of reference " << b.reference_sequence << " aligned over " << al.cells << " cells by "
                << al.correction(0) << " m, tilt " << al.tilt_deg() << " deg (gradient east " << al.gradient.x() << ", north "
                << al.gradient.y() << (o.align.fit_tilt ? ", applied)" : ", judged only)");
        if (const auto z = MeanHeight(b)) ground_z.store(*z);
        auto st = p.map_->Insert(b, now);
        if (!st.ok()) return st.status();
        VLOG(1) << "map: batch of " << b.points.size() << " points, " << st->points_used << " used, " << st->modified.size()
                << " blocks modified";
        p.scorer_->Update(*st);
        p.points_.fetch_add(st->points_used);
        if (p.batch_observer_) p.batch_observer_(b);
      }
      return Status::Ok();
    };
    auto add = [&](const Stamped& s, const cv::Mat& und, std::optional<double> gz) -> Status {
      Frame f;
      f.sequence = s.frame->sequence;
      f.timestamp = s.frame->timestamp;
      f.image = und;
      auto r = mapper.AddFrame(f, s.world_from_cam, {}, gz);
      if (!r.ok()) return r.status();
      if (r->refine_ran) {
        ++p.refine_tried_;
        const depth::PoseRefiner::Result& rf = r->refine;
        if (rf.refined) ++p.refine_used_;
        p.refine_us_.fetch_add(static_cast<int64_t>(r->refine_ms * 1000));
        VLOG(1) << "depth: frame " << f.sequence << (rf.refined ? " refined" : " kept its stamp (" + rf.fallback + ")")
                << ", correction " << rf.rotation_deg << " deg, " << rf.translation_m << " m, " << r->refine_ms << " ms";
      }
      if (r->restarted_on_refusal) {
        const int n = ++p.depth_restarts_on_refusal_;
        LOG(WARNING) << "depth: every reference refused " << o.depth.max_refused_streak << " frames in a row, up to frame "
                     << f.sequence << " (" << r->refused_why << "): retired " << r->retired_on_refusal
                     << " reference(s), this frame starts afresh; " << n << " restart(s) so far";
      }
      if (r->frame_refused) {
        const int n = ++p.depth_refused_;
        if (n == 1 || n % 100 == 0) {
          LOG(WARNING) << "depth: frame " << f.sequence << " refused by " << r->refused << " reference(s): " << r->refused_why
                       << "; " << n << " so far";
        }
      } else if (r->retired_on_refusal > 0) {
        const int n = (p.depth_retired_on_refusal_ += r->retired_on_refusal);
        if (n == r->retired_on_refusal || n / 100 != (n - r->retired_on_refusal) / 100) {
          LOG(INFO) << "depth: frame " << f.sequence << " retired " << r->retired_on_refusal
                    << " reference(s) that refused it (" << r->refused_why << ") while another took it; " << n << " so far";
        }
      }
      return insert(std::move(r->batches), f.timestamp.seconds());
    };
    auto start = [&]() -> Status {
      started = true;
      std::optional<double> gz;
      if (first.size() > 1) {
        auto g = depth::GroundHeightByPlaneSweep(first_und.front(), first.front()->world_from_cam, first_und.back(),
                                                 first.back()->world_from_cam, p.camera_.K());
        if (g.ok()) gz = *g;
      }
      if (!gz) gz = first.front()->world_from_cam.t.z() - 100;  // no baseline yet: a guess the filter corrects
      ground_z.store(*gz);
      for (size_t i = 0; i < first.size(); ++i) TD_RETURN_IF_ERROR(add(*first[i], first_und[i], i == 0 ? gz : std::nullopt));
      first.clear();
      first_und.clear();
      return Status::Ok();
    };
    while (auto item = to_map.Pop()) {
      Work(3, to_map.size() + 1, [&]() -> Status {
        if (const TargetHit* h = std::get_if<TargetHit>(&*item)) {
          std::lock_guard lock(p.map_mutex_);
          p.map_->AddTargetDetection(h->xy, h->quality);
          map::InsertStats st;
          st.modified.push_back(p.map_->KeyOf(h->xy.x(), h->xy.y()));
          p.scorer_->Update(st);
          return Status::Ok();
        }
        const auto& s = std::get<std::shared_ptr<const Stamped>>(*item);
        cv::Mat und = UndistortImage(s->frame->image, p.camera_);
        ++mapped;
        if (progress) progress(mapped, std::max(total, mapped));
        if (!started) {
          first.push_back(s);
          first_und.push_back(und);
          return first.size() > sweep_at ? start() : Status::Ok();
        }
        return add(*s, und, std::nullopt);
      });
    }
    Work(3, 0, [&]() -> Status {
      if (!started && !first.empty()) TD_RETURN_IF_ERROR(start());
      double now = 0;
      {
        std::lock_guard lock(p.results_mutex_);
        if (!p.times_.empty()) now = p.times_.rbegin()->second.seconds();
      }
      return insert(mapper.Flush(), now);
    });
  }
};

Pipeline::Pipeline(const PipelineOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                   const Geodetic& origin)
    : o_(options),
      camera_(camera),
      cam_from_body_(cam_from_body),
      origin_(origin),
      map_(std::make_unique<map::ElevationMap>(options.map)),
      scorer_(std::make_unique<map::LandingScorer>(*map_, options.landing)) {
  for (const char* n : {"capture", "tracking", "stamping", "mapping", "detection"}) {
    StageStats s;
    s.name = n;
    stats_.push_back(s);
  }
}

Pipeline::~Pipeline() = default;

Status Pipeline::LoadMap(const std::string& path) {
  std::lock_guard lock(map_mutex_);
  auto r = map::LoadSnapshot(path, map_.get(), &origin_);
  if (!r.ok()) return r.status();
  scorer_->UpdateAll();
  return Status::Ok();
}

Status Pipeline::SaveMap(const std::string& path) const {
  std::lock_guard lock(map_mutex_);
  return map::SaveSnapshot(path, *map_, origin_);
}

Status Pipeline::Run(FrameSource& source, const std::function<void(int, int)>& progress) {
  TD_RETURN_IF_ERROR(o_.Validate());
  TD_RETURN_IF_ERROR(camera_.Validate());
  queued_frames_ = 0;
  taken_frames_ = 0;
  Impl impl(*this, source, progress);
  WarmOpenCvExpressionSingletons();
  // Start downstream first; shut down and join upstream first.
  std::thread mapping([&] { impl.Map(); });
  std::thread detecting([&] { impl.Detect(); });
  std::thread motion([&] { impl.TrackAndStamp(); });
  std::thread capture([&] { impl.Capture(); });
  capture.join();
  motion.join();
  detecting.join();
  impl.to_map.Shutdown();
  mapping.join();
  {
    std::lock_guard lock(stats_mutex_);
    stats_[0].drops = impl.frames.dropped();
  }
  return impl.source_status;
}

map::AlignmentCounters Pipeline::alignment() const {
  std::lock_guard lock(results_mutex_);
  return alignment_;
}

std::vector<StageStats> Pipeline::stats() const {
  std::lock_guard lock(stats_mutex_);
  return stats_;
}

std::optional<Pipeline::CameraView> Pipeline::camera_view() const {
  std::lock_guard lock(view_mutex_);
  return view_;
}

std::map<uint64_t, Rigid3d> Pipeline::poses() const {
  std::lock_guard lock(results_mutex_);
  return poses_;
}

std::optional<Rigid3d> Pipeline::pose(uint64_t sequence) const {
  std::lock_guard lock(results_mutex_);
  const auto it = poses_.find(sequence);
  if (it == poses_.end()) return std::nullopt;
  return it->second;
}

std::map<uint64_t, Rigid3d> Pipeline::truth_poses() const {
  std::lock_guard lock(results_mutex_);
  return truth_;
}

std::map<std::string, int> Pipeline::stamp_flags() const {
  std::lock_guard lock(results_mutex_);
  return flags_;
}

Pipeline::PoseRefinementStats Pipeline::pose_refinement() const {
  PoseRefinementStats st;
  st.tried = refine_tried_.load();
  st.refined = refine_used_.load();
  st.mean_ms = st.tried > 0 ? refine_us_.load() / 1000.0 / st.tried : 0;
  return st;
}

std::map<std::string, int> Pipeline::frames_skipped() const {
  std::lock_guard lock(results_mutex_);
  return skipped_;
}

std::map<uint64_t, Timestamp> Pipeline::frame_times() const {
  std::lock_guard lock(results_mutex_);
  return times_;
}

}  // namespace touchdown
