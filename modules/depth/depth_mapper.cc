#include "modules/depth/depth_mapper.h"

#include <sstream>

namespace touchdown::depth {

Status DepthMapper::Options::Validate() const {
  TD_RETURN_IF_ERROR(parallax.Validate());
  TD_RETURN_IF_ERROR(filter.Validate());
  TD_RETURN_IF_ERROR(plane_fit.Validate());
  std::ostringstream e;
  if (max_frames_per_reference < 2 || max_frames_per_reference > 1000) {
    e << "depth.max_frames_per_reference must be in [2, 1000], got " << max_frames_per_reference;
  }
  else if (reference_stride < 1 || reference_stride > max_frames_per_reference) e << "depth.reference_stride must be in [1, max_frames_per_reference], got " << reference_stride;
  else if (!(min_overlap >= 0 && min_overlap < 1)) e << "depth.min_overlap must be in [0, 1), got " << min_overlap;
  else if (max_active < 1 || max_active > 16) e << "depth.max_active must be in [1, 16], got " << max_active;
  else if (max_refused_streak < 0 || max_refused_streak > 1000) e << "depth.max_refused_streak must be in [0, 1000] (0 = never), got " << max_refused_streak;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

DepthMapper::DepthMapper(const Eigen::Matrix3d& K, int width, int height, const Options& options)
    : K_(K), width_(width), height_(height), options_(options) {}

PointBatch DepthMapper::Retire(Active& a) {
  PointBatch batch = a.parallax->Points(options_.filter);
  if (const auto z = MeanHeight(batch)) last_ground_z_ = *z;
  return batch;
}

StatusOr<DepthMapper::FrameResult> DepthMapper::AddFrame(const Frame& frame, const Rigid3d& world_from_cam,
                                                         const std::vector<Eigen::Vector3d>& sparse,
                                                         std::optional<double> ground_z) {
  TD_RETURN_IF_ERROR(options_.Validate());
  TD_RETURN_IF_ERROR(ValidateMonoImage(frame.image, width_, height_).WithContext("frame " + std::to_string(frame.sequence)));
  if (!world_from_cam.IsFinite()) return Status::Error("frame " + std::to_string(frame.sequence) + ": pose is not finite");
  FrameResult result;
  result.world_from_cam = world_from_cam;
  // The pose: refined once, against the most settled reference that can
  // (the oldest whose last frame still overlapped it by half, else the
  // oldest that can), and used by every reference and for a new one.
  PlanarParallax* refiner = nullptr;
  for (Active& a : active_) {
    if (!a.parallax->CanRefine()) continue;
    if (!refiner) refiner = a.parallax.get();
    if (a.parallax->last_valid_fraction() >= 0.5) {
      refiner = a.parallax.get();
      break;
    }
  }
  if (refiner) {
    auto r = refiner->RefinePose(frame.image, world_from_cam);
    if (!r.ok()) return r.status();
    result.refine_ran = true;
    result.refine = r->result;
    result.refine_ms = r->ms;
    result.world_from_cam = r->world_from_cam;
  }
  const Rigid3d& pose = result.world_from_cam;
  // Existing references take the frame first, oldest first; then retire on
  // count, overlap, or a refusal a sibling did not share (FrameResult).
  std::vector<char> refused_by(active_.size(), 0), retire(active_.size(), 0);
  int took = 0;
  for (size_t k = 0; k < active_.size(); ++k) {
    auto stats = active_[k].parallax->AddFrame(frame.image, pose);
    if (!stats.ok()) return stats.status();
    if (!stats->refused.empty()) {
      refused_by[k] = 1;
      if (result.refused++ == 0) result.refused_why = stats->refused;
    }
    took += stats->used ? 1 : 0;
    const bool full = active_[k].parallax->frames() >= options_.max_frames_per_reference;
    const bool left = stats->valid_fraction < options_.min_overlap;
    retire[k] = full || left;
  }
  result.frame_refused = result.refused > 0 && took == 0;
  for (size_t k = 0; k < active_.size(); ++k) {
    if (refused_by[k] && took > 0 && !retire[k]) {
      retire[k] = 1;
      ++result.retired_on_refusal;
    }
  }
  std::vector<Active> kept;
  for (size_t k = 0; k < active_.size(); ++k) {
    if (retire[k]) result.batches.push_back(Retire(active_[k]));
    else kept.push_back(std::move(active_[k]));
  }
  active_ = std::move(kept);
  refused_streak_ = result.frame_refused ? refused_streak_ + 1 : 0;
  if (result.frame_refused && options_.max_refused_streak > 0 && refused_streak_ >= options_.max_refused_streak) {
    // Lost registration (Options::max_refused_streak): all retire, this frame starts afresh.
    for (Active& a : active_) result.batches.push_back(Retire(a));
    result.retired_on_refusal += static_cast<int>(active_.size());
    active_.clear();
    result.restarted_on_refusal = true;
    refused_streak_ = 0;
  } else if (result.frame_refused) {  // as if it never came: it neither counts towards the stride nor starts a reference
    result.active_references = static_cast<int>(active_.size());
    return result;
  }
  ++frames_since_start_;
  if (active_.empty() || frames_since_start_ >= options_.reference_stride) {
    if (static_cast<int>(active_.size()) >= options_.max_active) {
      result.batches.push_back(Retire(active_.front()));
      active_.erase(active_.begin());
    }
    // Reference plane: robust fit to the features, else a horizontal plane
    // at the ground height we know best.
    StatusOr<ReferencePlane> plane = Status::Error("no features");
    if (static_cast<int>(sparse.size()) >= options_.plane_fit.min_points) {
      plane = FitPlaneToWorldPoints(sparse, pose, options_.plane_fit);
    }
    if (!plane.ok()) {
      const std::optional<double> z = ground_z ? ground_z : last_ground_z_;
      if (!z) return Status::Error("frame " + std::to_string(frame.sequence) +
                                   ": no feature points and no ground height for the reference plane");
      plane = PlaneFromHeight(*z, pose);
      // Until a batch gives a measured height, later references start from this one.
      if (!last_ground_z_) last_ground_z_ = *z;
    }
    auto p = std::make_unique<PlanarParallax>(K_, width_, height_, options_.parallax);
    for (const Active& a : active_) {  // the newest reference's typical residual judges the new one's first frames
      if (a.parallax->typical_frame_sigma() > 0) p->set_prior_frame_sigma(a.parallax->typical_frame_sigma());
    }
    const Status s = p->Reset(frame.image, pose, *plane, frame.timestamp, frame.sequence);
    if (s.ok()) {
      active_.push_back({std::move(p), frame.sequence});
      result.started_reference = true;
      frames_since_start_ = 0;
    } else {
      return s.WithContext("frame " + std::to_string(frame.sequence));
    }
  }
  result.active_references = static_cast<int>(active_.size());
  return result;
}

std::vector<PointBatch> DepthMapper::Flush() {
  std::vector<PointBatch> out;
  for (Active& a : active_) out.push_back(Retire(a));
  active_.clear();
  return out;
}

}  // namespace touchdown::depth
