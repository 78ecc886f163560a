#pragma once
// Reference management for RMFPP (DESIGN §5): staggered references (a new one
// every `reference_stride` frames, so at least two are active and coverage
// has no gaps), each retired after `max_frames_per_reference` frames or when
// its footprint overlap with the current frame falls below `min_overlap`,
// or when it refuses a frame a sibling takes, or after a streak of frames
// all of them refused; a retired reference emits its filtered points as one batch.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/image.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/terrain_points.h"
#include "modules/depth/planar_parallax.h"
#include "modules/depth/reference_plane.h"

namespace touchdown::depth {

class DepthMapper {
 public:
  struct Options {
    PlanarParallax::Options parallax;
    PlanarParallax::FilterOptions filter;
    PlaneFitOptions plane_fit;
    int max_frames_per_reference = 40;  // retire after this many frames
    int reference_stride = 20;          // start a reference every this many frames (<= max/2 keeps >= 2 active)
    double min_overlap = 0.3;           // retire when less of the reference warps into the frame
    int max_active = 4;                 // memory bound on simultaneous references
    // Frames every active reference refused in a row before they all retire
    // and the next frame starts afresh: the references have lost
    // registration to the present (the stamps stepped or drifted while the
    // vehicle hovered or turned, and a reference that never counts a refused
    // frame never fills or leaves). Without this a hover on drifted stamps
    // was refused frame after frame, forever. A burst of bad frames costs
    // its own length plus this many good ones. 0 = never.
    int max_refused_streak = 3;
    Status Validate() const;
  };

  struct FrameResult {
    std::vector<PointBatch> batches;  // references retired at this frame
    int active_references = 0;
    bool started_reference = false;
    // Active references that refused the frame (PlanarParallax::FrameStats::refused),
    // and the first one's reason. `frame_refused`: every reference that
    // judged the frame refused it (a black or garbage frame, a stamp far
    // off); it is as if it never came, and starts no reference either.
    // Otherwise the references that refused a frame a sibling took have
    // lost registration to the present (their stamps drifted from this
    // one's, or the scene changed): they retire with what they hold
    // (`retired_on_refusal` of them, in `batches`).
    int refused = 0;
    std::string refused_why;
    bool frame_refused = false;
    int retired_on_refusal = 0;
    // The frame completed a streak of Options::max_refused_streak refused
    // frames: every reference retired (in `batches`, counted in
    // retired_on_refusal) and this frame started a new one.
    bool restarted_on_refusal = false;
    // The frame's pose as folded in: refined against the most settled
    // active reference (PlanarParallax::RefinePose) when one can, else the
    // stamp. refine_ran: a reference tried, and `refine` says how it went.
    Rigid3d world_from_cam;
    bool refine_ran = false;
    PoseRefiner::Result refine;
    double refine_ms = 0;
  };

  DepthMapper(const Eigen::Matrix3d& K, int width, int height, const Options& options);

  // `sparse_points_world`: 3-D features from motion stamping for the reference
  // plane; when too few, the plane is horizontal at `ground_z` (the mean
  // terrain height under the footprint, e.g. from the map or previous
  // batches), or at the last emitted batch's mean height.
  StatusOr<FrameResult> AddFrame(const Frame& frame, const Rigid3d& world_from_cam,
                                 const std::vector<Eigen::Vector3d>& sparse_points_world,
                                 std::optional<double> ground_z);
  // Retires every active reference (end of sequence or shutdown).
  std::vector<PointBatch> Flush();
  int active() const { return static_cast<int>(active_.size()); }

 private:
  struct Active {
    std::unique_ptr<PlanarParallax> parallax;
    uint64_t start_sequence;
  };
  PointBatch Retire(Active& a);

  Eigen::Matrix3d K_;
  int width_, height_;
  Options options_;
  std::vector<Active> active_;
  int frames_since_start_ = 0;
  int refused_streak_ = 0;  // consecutive frames every active reference refused
  std::optional<double> last_ground_z_;
};

}  // namespace touchdown::depth
