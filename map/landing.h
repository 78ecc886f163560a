#pragma once
// Landing quality (seed §2.4, DESIGN §7): after each batch, an integral
// image of the per-block statistics over the modified area plus the site
// radius gives every affected block's site (itself and its radius of
// neighbour blocks) in O(1), whatever the radius. Beyond the seed: obstacle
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
  int site_radius_blocks = 1;         // site = (2r+1)^2 blocks: 15 m square for 5 m blocks (room for a 5 m-radius disc)
  double max_slope_deg = 4.0;         // best-fit plane from horizontal
  double max_rms_m = 0.1;             // plane-fit error
  double max_obstacle_m = 0.3;        // highest cell above its block's plane
  double max_unknown_fraction = 0.2;  // unknown or low-evidence cells
  double desired_appearance = 0.5;
  double max_appearance_diff = 1.0;   // |mean appearance - desired|; 1 = any
  double max_appearance_var = 1.0;    // 1 = any
  // Score = sum of term / weight scale (lower is better).
  double w_slope = 1.0 / 4.0, w_rms = 1.0 / 0.1, w_unknown = 1.0 / 0.2, w_appearance = 0.0, w_appearance_var = 0.0,
         w_target = 0.5, w_obstacle = 1.0 / 0.3;
  Status Validate() const;
};

struct SiteQuality {
  // slope_deg / rms_m: the worst of the whole site and its four 2x2-block
  // quadrant windows (each holding the site's block; together they cover a
  // disc of one block radius, which a plane over the whole site can smooth
  // over); site_*: the whole site's plane alone.
  double slope_deg = 90, rms_m = 0, site_slope_deg = 90, site_rms_m = 0;
  double unknown_fraction = 1, appearance_mean = 0, appearance_var = 0;
  double target_quality = 1;  // mean detection quality (lower = more confident); 1 without detections
  double target_count = 0;
  double obstacle_m = 0, elevation_m = 0;
  double score = 0;
  bool complete = false;  // every block of the site exists
  bool candidate = false;
};

class LandingScorer {
 public:
  LandingScorer(const ElevationMap& map, const LandingCriteria& criteria);

  // Rescores every block whose site contains a modified block; drops
  // recycled blocks. Work: linear in the modified area (plus radius).
  void Update(const InsertStats& insert);
  // Rescores everything (after loading a snapshot).
  void UpdateAll();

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

  // Site statistics by brute force over the blocks (for tests).
  LevelStats SiteStatsBruteForce(const BlockKey& k) const;

 private:
  void Rescore(int kx0, int ky0, int kx1, int ky1);
  SiteQuality Score(const LevelStats& s, const LevelStats* quadrants, int n_quadrants, double obstacle,
                    const Eigen::Vector2d& centre, bool complete) const;
  void SetCandidate(const BlockKey& k, const SiteQuality& q);

  const ElevationMap& map_;
  LandingCriteria criteria_;
  std::unordered_map<BlockKey, SiteQuality, BlockKeyHash> quality_;
  std::set<std::pair<double, int64_t>> queue_;  // (score, packed key)
  std::unordered_map<BlockKey, double, BlockKeyHash> queued_score_;
};

}  // namespace touchdown::map
