#pragma once
// Landing quality (seed §2.4, DESIGN §7): after each batch, an integral
// image of the per-block statistics over the modified area plus the site
// radius gives every affected block's site in O(1), whatever the radius.
// The statistics are kept per half-block quadrant, so a site is a square
// centred on its block's centre (the landing point): 2r blocks a side for a
// site radius of r blocks (the block itself for r = 0), the square around
// the disc of radius r blocks the vehicle needs. Slope and plane error are
// the worse of that square and the cross inside it (the square less its
// corner quarters), which together bound the disc's own plane far better
// than either alone (on the truth DEMs: no site where both pass and the
// disc fails). Beyond the seed: obstacle
// height (the highest cell above its block's plane) combined over the site
// with a sliding max, and low-evidence cells counting as unknown.

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "map/elevation_map.h"
#include "modules/common/status.h"

namespace touchdown::map {

struct LandingCriteria {
  int site_radius_blocks = 1;         // site = square of 2r blocks a side centred on the block: 10 m for 5 m blocks (holds a 5 m-radius disc)
  double max_slope_deg = 4.0;         // best-fit plane from horizontal
  // A site passes the slope test only when slope + slope_margin_sigmas x its
  // sigma is within max_slope_deg. The sigma treats the map's errors as
  // correlated over error_correlation_m (depth errors are: one reference's
  // window estimates share frames, poses and plane) and independent between
  // references: the plane fit's sigma (every point independent) times
  // error_correlation_m x sqrt(points per m^2 per reference), at least 1
  // (the references per cell: the batches it fused, ElevationMap::Insert).
  // 3: over issue 22's campaign (30 worlds it was not tuned on, truth
  // poses) the normalised site-slope errors' p5 was -2.39 sigma; at 2
  // sigma 6 of its 25 false-safe sites were slope ones, at 3 none (recall
  // 0.81 -> 0.77). The rest were rocks the map under-estimates.
  double slope_margin_sigmas = 3.0;
  double error_correlation_m = 2.4;  // calibrated on seq120: normalised site-slope errors p5/p95 -1.59 / +1.75
  double max_rms_m = 0.1;             // plane-fit error
  double max_obstacle_m = 0.3;        // highest cell above its block's plane
  // A candidate's obstacle test: every cell of the site's disc must be within
  // max_obstacle_m above the site's plane by this many of its sigmas
  // (CellSigma), the slope's rule. Off by default, measured (truth poses):
  // the site's highest cell is already the largest of ~1600 noisy cells
  // (+0.14 m over the truth's on seq120), and a margin on top of it costs
  // recall 0.78 -> 0.64 at 0.5 sigma, 0.37 at 1, 0 at 2, while the
  // false-safe sites it is meant for are rocks the read-out smooths (a
  // half-ellipsoid of radius a seen through a kernel of variance s^2 per
  // axis reads h (1 - s^2 / a^2): 0.7-0.8 h from 115 m), a resolution bias
  // that the cells' sigma does not describe.
  double obstacle_margin_sigmas = 0.0;
  // Resolution. The narrowest obstacle of the limit's height the test must
  // find, as the radius of its footprint: a half-ellipsoid of radius a read
  // through a kernel of sigma s (TerrainPoint::kernel_m) peaks at
  // ObstacleReadFraction(s, a) of its height, so a candidate is `resolved`
  // only when every deciding cell, divided by that fraction, is within
  // max_obstacle_m. 0.36 m: a 0.3 m rock 0.72 m across (the simulator's
  // narrowest rocks are 1.2x as wide as high). Measured over issue 22's
  // campaign: rocks of radius 2-3 pixels read 0.47-0.97 of their height,
  // from 3.5 pixels up 0.9-1.1; all its false-safe sites were 0.3-0.54 m
  // rocks of radius 0.4-0.6 m read at 0.16-0.29 m from 85-126 m. Narrower
  // obstacles (posts, stakes) are beyond any setting here: fly lower.
  // 0 turns the rule off: every candidate counts as resolved.
  double obstacle_min_radius_m = 0.36;
  double max_unknown_fraction = 0.2;  // unknown or low-evidence cells
  // A block vouches for a site only with at least this fraction of its
  // finest-level (0.25 m) cells known; otherwise its cells count as unknown. Coarser cells average a 0.3 m rock away, and points
  // whose pixels are coarser than the finest cell never reach it (from
  // 200 m a 640-pixel camera's pixel is 0.36 m), so this is the test that
  // the ground was seen finely enough to find the rocks at all.
  double min_fine_known_fraction = 0.5;
  double desired_appearance = 0.5;
  double max_appearance_diff = 1.0;   // |mean appearance - desired|; 1 = any
  double max_appearance_var = 1.0;    // 1 = any
  // Score = sum of term / weight scale (lower is better).
  double w_slope = 1.0 / 4.0, w_rms = 1.0 / 0.1, w_unknown = 1.0 / 0.2, w_appearance = 0.0, w_appearance_var = 0.0,
         w_target = 0.5, w_obstacle = 1.0 / 0.3;
  Status Validate() const;
};

struct SiteQuality {
  // The site's best-fit planes (the square's and the cross's, the worse of
  // the two): angle from horizontal and the terrain's RMS departure from
  // the plane (measurement noise taken out).
  double slope_deg = 90, rms_m = 0;
  double slope_sigma_deg = 0;  // of slope_deg (the larger of the two planes'), errors correlated over LandingCriteria::error_correlation_m
  double unknown_fraction = 1, appearance_mean = 0, appearance_var = 0;
  double target_quality = 1;  // mean detection quality (lower = more confident); 1 without detections
  double target_count = 0;
  double obstacle_m = 0, elevation_m = 0;
  // The obstacle test's figures for a site that passes the others: the
  // sigma of the highest cell (obstacle_m's), and the highest cell plus
  // obstacle_margin_sigmas x its sigma over the disc, which the test judges.
  // 0 and obstacle_m where the site failed before the obstacle test.
  double obstacle_sigma_m = 0, obstacle_bound_m = 0;
  // The share of the disc no level sees precisely enough for the obstacle
  // test (MapOptions::obstacle_cell_sigma_m); a candidate keeps it within
  // max_unknown_fraction. 0 where the site failed before the obstacle test.
  double obstacle_unseen_fraction = 0;
  // Resolution (LandingCriteria::obstacle_min_radius_m): the deciding cells'
  // heights (+ margin) each over the fraction a narrowest obstacle reads at
  // through that cell's kernel, their largest; and the largest kernel sigma.
  // The bound over the positions whose deciding cell resolves (a narrowest
  // obstacle reads at least half its height through its kernel), the
  // kernel over all (infinite where unknown); the rest of the disc, with
  // the unseen, is obstacle_unresolved_fraction. A
  // candidate is `resolved` when the bound is within max_obstacle_m and that
  // fraction within max_unknown_fraction: the map resolves the obstacles it
  // must find. An unresolved candidate is a place to look closer at (the
  // planner's spiral), not to land on.
  double obstacle_resolved_m = 0, obstacle_kernel_m = 0, obstacle_unresolved_fraction = 0;
  bool resolved = false;
  double edge_cells = 0;  // cells of the site square holding height-discontinuity points (any: not a candidate)
  double score = 0;
  bool complete = false;  // every block of the site exists
  bool candidate = false;
};

// The peak of a half-ellipsoid of footprint radius `radius_m` (height 1)
// seen through an isotropic Gaussian kernel of sigma `kernel_m`: the
// fraction of its height the map reads at its centre,
// integral_0^1 sqrt(1 - r^2) (r / q^2) exp(-r^2 / 2 q^2) dr with q = s / a
// (1 - q^2 for small q; 0.68 at q = 0.5, 0.39 at 0.8).
double ObstacleReadFraction(double kernel_m, double radius_m);

class LandingScorer {
 public:
  LandingScorer(const ElevationMap& map, const LandingCriteria& criteria);

  // Rescores every block whose site contains a modified block; drops
  // recycled blocks. Work: linear in the modified area (plus radius).
  void Update(const InsertStats& insert);
  // Rescores everything (after loading a snapshot).
  void UpdateAll();
  // The per-axis sigma of one reference's tilt error, common to all its
  // points (the stamps' absolute attitude: map::AlignmentCounters::
  // tilt_sigma_deg). A site's slope sigma adds it in quadrature, divided by
  // the square root of the references its cells average. Rescores
  // everything when it moved by more than a fifth since the last full
  // scoring (sites certified on a smaller sigma must not stay certified).
  void SetPoseTiltSigma(double deg);
  double pose_tilt_sigma_deg() const { return pose_tilt_sigma_deg_; }

  const SiteQuality* Quality(const BlockKey& k) const;
  struct Candidate {
    BlockKey key;
    double score;
  };
  // Candidates, best (lowest score) first.
  std::vector<Candidate> Candidates() const;
  // The best candidate within max_distance_m of `xy` (planner interface).
  std::optional<Candidate> BestNear(const Eigen::Vector2d& xy, double max_distance_m) const;
  size_t candidate_count() const { return queue_.size(); }

  // Site statistics by brute force over the cells (for tests): the square,
  // or the cross inside it.
  LevelStats SiteStatsBruteForce(const BlockKey& k, bool cross = false) const;

 private:
  void Rescore(int kx0, int ky0, int kx1, int ky1);
  // Every term but the obstacle height, which SetObstacle adds.
  // `site_plane`, when given, gets the square's plane fit.
  // `site_area_m2`: the square's area (the cross's is 3/4 of it).
  SiteQuality Score(const LevelStats& s, const LevelStats* cross, const Eigen::Vector2d& centre, double site_area_m2,
                    bool complete, PlaneFit* site_plane = nullptr) const;
  struct Obstacle {
    double height = 0, sigma = 0, bound = 0;  // the highest cell, its sigma; the highest cell + k sigma
    double unseen_fraction = 0;  // of the disc, where no level is precise enough (ElevationMap::ObstacleGrade)
    double resolved_bound = 0, kernel = 0;  // SiteQuality::obstacle_resolved_m, obstacle_kernel_m
    double unresolved_fraction = 0;         // SiteQuality::obstacle_unresolved_fraction
  };
  void SetObstacle(const Obstacle& obstacle, SiteQuality* q) const;
  int SiteHalfWidth() const;  // in half-block quadrants
  // The highest known cell inside the site's inscribed disc (the vehicle's) above `plane` (the site's own).
  Obstacle SiteObstacle(const BlockKey& k, const PlaneFit& plane) const;
  void SetCandidate(const BlockKey& k, const SiteQuality& q);

  // A block's chosen-level quadrant statistics as the site sees them (only
  // the cell count when it was not seen finely enough: min_fine_known_fraction).
  LevelStats QuadStats(const Block& b, int quadrant) const;
  bool Vouches(const Block& b) const;

  const ElevationMap& map_;
  LandingCriteria criteria_;
  std::unordered_map<BlockKey, SiteQuality, BlockKeyHash> quality_;
  std::set<std::pair<double, int64_t>> queue_;  // (score, packed key)
  std::unordered_map<BlockKey, double, BlockKeyHash> queued_score_;
  double pose_tilt_sigma_deg_ = 0, scored_tilt_sigma_deg_ = 0;
};

}  // namespace touchdown::map
