#pragma once
// Modular elevation and appearance map (seed §2.4, DESIGN §7): fixed-size
// square blocks in a hash table over integer block coordinates, only
// observed blocks present, each holding every resolution with elevation z,
// information w (= 1 / variance) and appearance a per cell, neighbour links
// both ways, a hard block cap with least-recently-accessed recycling,
// staleness, and incrementally maintained per-level statistics from which
// landing quality is scored (map/landing.h).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <list>
#include <memory>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "modules/common/status.h"
#include "modules/common/terrain_points.h"

namespace touchdown::map {

constexpr int kLevels = 3;

struct MapOptions {
  double block_size_m = 5.0;                             // side of a block
  std::array<double, kLevels> cell_size_m = {0.25, 0.5, 1.0};  // finest first; each divides the block
  int max_blocks = 50000;                                // memory bound (~13.4 KB each); least recently accessed recycled
  double stale_after_s = 1800;                           // a block not updated this long is reset on revisit
  int min_points_per_block = 20;                         // a batch creates/updates a block only with this many points in it
  double gate_sigmas = 5.0;                              // Mahalanobis gate between batches: a larger conflict resets the cell
  double min_evidence_sigma_m = 0.5;                     // cells with sigma_z above this count as unknown
  double known_fraction_for_level = 0.8;                 // a block uses its finest level with this known fraction
  // Cells of every level count towards the obstacle height only with their
  // sigma (CellSigma) at most this: a cell reads a limit-height (0.3 m)
  // obstacle at 3 of its sigmas only when its sigma is a third of it, and a
  // noisier cell tells a rock from noise no better than it certifies that
  // none is there. Its coarser parent, which averages more points, stands
  // in for it; where no level is this precise, the ground is unseen for the
  // obstacle test (LandingCriteria::max_unknown_fraction). Issue 22's
  // campaign (truth poses): the highest cell of 1 000 of 1 193 candidate
  // sites was a coarse cell of sigma 0.06-0.5 m (median 0.135) reading
  // 0.22-0.27 m over ground whose truth was 0.02-0.07 m.
  double obstacle_cell_sigma_m = 0.1;
  double max_abs_coordinate_m = 1e6;                     // points beyond are rejected (insane)
  Status Validate() const;
};

// Per block, level and half-block quadrant, maintained incrementally: counts
// and the weighted sums for the plane fit (coordinates relative to the map
// origin) and the appearance moments, over known cells.
struct LevelStats {
  double known = 0, total = 0;
  double target_count = 0, target_quality = 0;
  double w = 0, wx = 0, wy = 0, wz = 0, wxx = 0, wxy = 0, wxz = 0, wyy = 0, wyz = 0, wzz = 0;
  double a = 0, aa = 0;
  double points = 0;  // points fused into the known cells (their density sizes the correlated-error margin)
  double batches = 0; // per known cell, the batches that fused into it (independent references: they shrink that margin)
  double edges = 0;   // height-discontinuity points (TerrainPoint::edge) in the cells, known or not
  LevelStats& operator+=(const LevelStats& o);
  LevelStats& operator-=(const LevelStats& o);
};

struct BlockKey {
  int32_t x = 0, y = 0;
  bool operator==(const BlockKey& o) const { return x == o.x && y == o.y; }
};
struct BlockKeyHash {
  size_t operator()(const BlockKey& k) const {
    return std::hash<uint64_t>()((static_cast<uint64_t>(static_cast<uint32_t>(k.x)) << 32) | static_cast<uint32_t>(k.y));
  }
};

// One cell, 16 bytes: a point's update reads and writes one cache line.
struct MapCell {
  float z = 0;            // elevation [m]
  float w = 0;            // information [1/m^2] (0: never observed)
  float a = 0;            // appearance [0, 1]
  uint16_t points = 0;    // points fused since the cell's last reset (saturating)
  uint8_t edges = 0;      // height-discontinuity points (saturating)
  uint8_t batches = 0;    // batches (one per RMFPP reference) that fused points since the last reset (saturating)
};
static_assert(sizeof(MapCell) == 16);

// A cell's height sigma with the errors of one reference's points taken as
// one error: a batch's points share its stamp, plane and frames, so their
// errors are correlated over metres (LandingCriteria::error_correlation_m),
// not independent, and the information 1/sigma^2 = w they fused counts each
// batch once: sigma = sqrt(points / batches / w). For a 0.25 m cell (a point
// or two per reference) it is about w^-1/2; a 1 m cell fuses ~16 points per
// reference from 120 m, and its sigma is 4x the independent one.
inline double CellSigma(const MapCell& c) {
  if (!(c.w > 0)) return INFINITY;
  const double per_batch = c.batches > 0 ? std::max(1.0, static_cast<double>(c.points) / c.batches) : 1.0;
  return std::sqrt(per_batch / c.w);
}

struct Level {
  int n = 0;                   // cells per side
  std::vector<MapCell> cells;     // row-major from the south-west corner
  std::vector<uint8_t> targets;       // target detections per cell (saturating; rarely touched)
  std::vector<float> target_quality;  // their summed quality
  std::vector<uint64_t> touched;      // one bit per cell: touched by the batch being fused (always clear between batches)
  // Statistics of the block's four half-block quadrants (SW, SE, NW, NE:
  // index 2 * north + east), so that landing sites can be windows centred on
  // a block; a cell on the middle line of an odd-sized grid counts half to
  // each side (a quarter to each of four at the centre).
  std::array<LevelStats, 4> quad;
  LevelStats Stats() const;  // the whole block: the sum of the quadrants
  // The resolution of what this level fused: the information-weighted sum
  // of its points' read-out kernel variances (TerrainPoint::kernel_m^2) and
  // of the weights. Weighted as the heights are, so a closer look's precise
  // points set it as they set the cells. kernel_w 0: unknown (a snapshot
  // from before version 4).
  double kernel_w = 0, kernel_w_var = 0;
  // The horizontal sigma [m] of the kernel this level's heights were read
  // through, its cells' own box included; NaN when unknown.
  double KernelSigma(double cell_size_m) const {
    if (!(kernel_w > 0)) return NAN;
    return std::sqrt(kernel_w_var / kernel_w + cell_size_m * cell_size_m / 12);
  }
};

struct Block {
  BlockKey key;
  std::array<Level, kLevels> levels;
  std::array<Block*, 8> neighbours{};  // E, NE, N, NW, W, SW, S, SE
  double last_update_s = 0;
  uint64_t last_access = 0;
  std::list<BlockKey>::iterator lru;
  int chosen_level = kLevels - 1;
  // Per quadrant, the highest known cell above the block's own best-fit
  // plane (chosen level; every level's cells, see MapOptions::obstacle_cell_sigma_m).
  std::array<float, 4> max_residual_m{};

};

struct InsertStats {
  size_t points_in = 0, points_used = 0;
  size_t rejected_nonfinite = 0, rejected_variance = 0, rejected_far = 0, rejected_sparse_block = 0;
  size_t cells_reset = 0;  // gross conflicts
  size_t edge_points = 0;  // height-discontinuity points (obstacle evidence, not fused)
  size_t blocks_created = 0, blocks_recycled = 0, blocks_reset_stale = 0;
  size_t rejected_cap = 0;  // points in blocks the cap could not make room for
  // Levels whose statistics this batch updated once per touched cell rather
  // than once per point (dense batches; the sums come out the same).
  std::array<bool, kLevels> deferred_levels{};
  std::vector<BlockKey> modified;  // blocks this batch touched
  std::vector<BlockKey> recycled;  // blocks removed to make room
};

// Weighted least-squares plane z = a x + b y + c through a level's known
// cells (coordinates relative to `centre`).
struct PlaneFit {
  bool ok = false;
  double a = 0, b = 0, c = 0;  // c = height at `centre`
  double slope_deg = 90, rms_m = 0;
  // rms_m with the cells' own measurement noise taken out: with weights
  // w = 1/var, noise alone contributes (known - 3) to the weighted squared
  // residual sum; what is left is the terrain's departure from the plane.
  double terrain_rms_m = 0;
  // 1-sigma of slope_deg from the cells' variances taken as independent
  // (the least-squares covariance of the gradient, along it).
  double slope_sigma_deg = 0;
};
PlaneFit FitPlane(const LevelStats& s, const Eigen::Vector2d& centre);

class ElevationMap {
 public:
  explicit ElevationMap(const MapOptions& options);
  const MapOptions& options() const { return options_; }
  // Cells with less information (1 / sigma^2, from min_evidence_sigma_m) count as unknown.
  float min_known_weight() const { return w_min_; }
  // Whether a cell counts towards the obstacle height (MapOptions::obstacle_cell_sigma_m).
  bool ObstacleGrade(const MapCell& c) const { return c.w >= w_min_ && CellSigma(c) <= options_.obstacle_cell_sigma_m; }

  // Fuses one batch (world xyz, vertical variance, appearance). `now_s`
  // drives staleness. Bad points are skipped and counted; an empty batch is fine.
  // A batch should be one source of errors (one RMFPP reference): each cell
  // counts the batches it fused, and the landing scorer takes their errors as
  // independent of each other's.
  StatusOr<InsertStats> Insert(const PointBatch& batch, double now_s);
  // Target detections at world positions with quality (lower = more confident).
  void AddTargetDetection(const Eigen::Vector2d& xy, float quality);

  size_t block_count() const { return blocks_.size(); }
  const Block* Find(const BlockKey& k) const;
  BlockKey KeyOf(double x, double y) const;
  Eigen::Vector2d BlockOrigin(const BlockKey& k) const;  // south-west corner
  Eigen::Vector2d BlockCentre(const BlockKey& k) const;
  // Every block (unordered).
  std::vector<const Block*> Blocks() const;

  // Cell lookup at a level: elevation, variance (inf when unknown), appearance.
  struct CellValue {
    bool known = false;
    float z = 0, var = 0, a = 0;
  };
  CellValue Cell(double x, double y, int level) const;

  // Statistics of a block's level recomputed from its cells (for tests and
  // loading): per quadrant, and their sum.
  std::array<LevelStats, 4> RecomputeQuadStats(const Block& b, int level) const;
  LevelStats RecomputeStats(const Block& b, int level) const;
  // Bytes of cell storage per block.
  size_t bytes_per_block() const;

  // Replaces the whole content (persistence).
  void Clear();
  Block* CreateBlockForLoad(const BlockKey& k, double last_update_s);
  void FinishLoad();  // recompute stats and chosen levels

 private:
  Block* Touch(Block* b);
  Block* Create(const BlockKey& k, double now_s, InsertStats* stats);
  void ResetBlock(Block* b);
  void Link(Block* b);
  void Unlink(Block* b);
  void UpdateChosenLevel(Block* b);
  // The finest level whose cells are at least a point's pixel footprint.
  int FirstLevel(float footprint_m) const;
  // Contribution of one cell to its level's statistics.
  void AddCell(const Block& b, int level, int idx, double sign, std::array<LevelStats, 4>* q) const;

  MapOptions options_;
  std::unordered_map<BlockKey, std::unique_ptr<Block>, BlockKeyHash> blocks_;
  std::list<BlockKey> lru_;  // front = most recently accessed
  uint64_t clock_ = 0;
  uint64_t stats_batch_start_ = 0;  // blocks accessed at or after this belong to the current batch
  float w_min_;
};

}  // namespace touchdown::map
