#include "map/elevation_map.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace touchdown::map {
namespace {
constexpr int kDx[8] = {1, 1, 0, -1, -1, -1, 0, 1};
constexpr int kDy[8] = {0, 1, 1, 1, 0, -1, -1, -1};

// Quadrant columns (or rows) [lo, hi] of cell i on a side of n cells: the
// cell on the middle line of an odd n belongs to both halves.
inline void QuadSpan(int i, int n, int* lo, int* hi) {
  const int t = 2 * i + 1;
  *lo = t > n ? 1 : 0;
  *hi = t < n ? 0 : 1;
}

// A known cell's change, as differences of its contributions (an unknown
// cell contributes nothing): dk known count, dw weight, dwz = Δ(w z),
// dwzz = Δ(w z²), da = Δa, daa = Δ(a²), dn points, db batches.
struct CellDelta {
  double dk, dw, dwz, dwzz, da, daa, dn, db;
};
inline void ApplyDelta(LevelStats& S, const CellDelta& d, double x, double y) {
  S.known += d.dk; S.w += d.dw; S.wx += d.dw * x; S.wy += d.dw * y; S.wz += d.dwz;
  S.wxx += d.dw * x * x; S.wxy += d.dw * x * y; S.wxz += d.dwz * x; S.wyy += d.dw * y * y; S.wyz += d.dwz * y;
  S.wzz += d.dwzz; S.a += d.da; S.aa += d.daa; S.points += d.dn; S.batches += d.db;
}
// The delta to the quadrant(s) holding cell (i, j) of a side of n cells.
inline void ApplyDeltaToQuads(std::array<LevelStats, 4>& Q, int i, int j, int n, CellDelta d, double x, double y) {
  const int ti = 2 * i + 1 - n, tj = 2 * j + 1 - n;  // < 0: west / south half; 0: on the middle line
  if (ti != 0 && tj != 0) {  // the usual case
    ApplyDelta(Q[2 * (tj > 0) + (ti > 0)], d, x, y);
    return;
  }
  int i0, i1, j0, j1;
  QuadSpan(i, n, &i0, &i1);
  QuadSpan(j, n, &j0, &j1);
  const double f = 1.0 / ((i1 - i0 + 1) * (j1 - j0 + 1));
  d = {f * d.dk, f * d.dw, f * d.dwz, f * d.dwzz, f * d.da, f * d.daa, f * d.dn, f * d.db};
  for (int qj = j0; qj <= j1; ++qj)
    for (int qi = i0; qi <= i1; ++qi) ApplyDelta(Q[2 * qj + qi], d, x, y);
}
inline CellDelta operator+(const CellDelta& a, const CellDelta& b) {
  return {a.dk + b.dk, a.dw + b.dw, a.dwz + b.dwz, a.dwzz + b.dwzz, a.da + b.da, a.daa + b.daa, a.dn + b.dn, a.db + b.db};
}
// A known cell's whole contribution, times sign (0 for none).
inline CellDelta Contribution(const MapCell& c, double sign) {
  const double sw = sign * c.w, z = c.z, a = c.a;
  return {sign, sw, sw * z, sw * z * z, sign * a, sign * a * a, sign * c.points, sign * c.batches};
}

// Fuses point p (information wp) into cell c: inverse-variance weighted, or
// reset to the point when the batch's first point in the cell (`first`)
// conflicts with what earlier batches left by more than the gate (the scene
// changed, or the earlier estimate was wrong; counted in *resets when given).
// Points of one batch are one observation of the cell's square: a conflict
// among them is relief inside the square (a wall, a canopy rim), so they are
// averaged, and the cell holds the mean of what its square showed, not
// whichever side the raster order visited last.
inline void Fuse(const TerrainPoint& p, float wp, float gate2, bool first, MapCell* c, size_t* resets) {
  if (c->w <= 0) {
    c->z = p.xyz.z(); c->w = wp; c->a = p.appearance; c->points = 1; c->batches = 1;
    return;
  }
  const float dz = p.xyz.z() - c->z;
  const float wn = c->w + wp;
  if (first && dz * dz * (c->w * wp) > gate2 * wn) {  // dz^2 > gate^2 (1/w + 1/wp): gross conflict, the scene changed
    c->z = p.xyz.z(); c->w = wp; c->a = p.appearance; c->points = 1; c->batches = 1;
    if (resets) ++*resets;
    return;
  }
  const float f = wp / wn;
  c->z += f * dz;
  c->a += f * (p.appearance - c->a);
  c->w = wn;
  if (c->points < 65535) ++c->points;
  if (first && c->batches < 255) ++c->batches;
}

// Edge points (counts only) to the quadrant(s) holding cell (i, j).
inline void AddEdgesToQuads(std::array<LevelStats, 4>& Q, int i, int j, int n, double de) {
  int i0, i1, j0, j1;
  QuadSpan(i, n, &i0, &i1);
  QuadSpan(j, n, &j0, &j1);
  const double f = de / ((i1 - i0 + 1) * (j1 - j0 + 1));
  for (int qj = j0; qj <= j1; ++qj)
    for (int qi = i0; qi <= i1; ++qi) Q[2 * qj + qi].edges += f;
}

}  // namespace

LevelStats Level::Stats() const {
  LevelStats s = quad[0];
  s += quad[1];
  s += quad[2];
  s += quad[3];
  return s;
}

LevelStats& LevelStats::operator+=(const LevelStats& o) {
  known += o.known; total += o.total; target_count += o.target_count; target_quality += o.target_quality;
  w += o.w; wx += o.wx; wy += o.wy; wz += o.wz; wxx += o.wxx; wxy += o.wxy; wxz += o.wxz; wyy += o.wyy; wyz += o.wyz;
  wzz += o.wzz; a += o.a; aa += o.aa; points += o.points; batches += o.batches; edges += o.edges;
  return *this;
}
LevelStats& LevelStats::operator-=(const LevelStats& o) {
  known -= o.known; total -= o.total; target_count -= o.target_count; target_quality -= o.target_quality;
  w -= o.w; wx -= o.wx; wy -= o.wy; wz -= o.wz; wxx -= o.wxx; wxy -= o.wxy; wxz -= o.wxz; wyy -= o.wyy; wyz -= o.wyz;
  wzz -= o.wzz; a -= o.a; aa -= o.aa; points -= o.points; batches -= o.batches; edges -= o.edges;
  return *this;
}

PlaneFit FitPlane(const LevelStats& s, const Eigen::Vector2d& c) {
  PlaneFit f;
  if (s.known < 3 || s.w <= 0) return f;
  // Moments about the centre: X = x - cx, Y = y - cy.
  const double cx = c.x(), cy = c.y();
  const double W = s.w, X = s.wx - cx * W, Y = s.wy - cy * W, Z = s.wz;
  const double XX = s.wxx - 2 * cx * s.wx + cx * cx * W, YY = s.wyy - 2 * cy * s.wy + cy * cy * W;
  const double XY = s.wxy - cx * s.wy - cy * s.wx + cx * cy * W;
  const double XZ = s.wxz - cx * s.wz, YZ = s.wyz - cy * s.wz;
  Eigen::Matrix3d A;
  A << XX, XY, X, XY, YY, Y, X, Y, W;
  const Eigen::Vector3d rhs(XZ, YZ, Z);
  Eigen::FullPivLU<Eigen::Matrix3d> lu(A);
  if (lu.rank() < 3) return f;
  const Eigen::Vector3d p = lu.solve(rhs);
  f.a = p.x();
  f.b = p.y();
  f.c = p.z();
  const double sse = std::max(0.0, s.wzz - p.dot(rhs));
  f.rms_m = std::sqrt(sse / W);
  f.terrain_rms_m = std::sqrt(std::max(0.0, sse - std::max(0.0, s.known - 3)) / W);
  const double g = std::hypot(f.a, f.b);
  f.slope_deg = std::atan(g) * 180 / M_PI;
  // With weights 1 / variance, cov(a, b, c) = A^-1; the slope's variance is
  // that of |(a, b)| along the gradient (either axis's larger when flat).
  const Eigen::Matrix2d cov = lu.inverse().topLeftCorner<2, 2>();
  const double var_g = g > 1e-9 ? Eigen::Vector2d(f.a / g, f.b / g).dot(cov * Eigen::Vector2d(f.a / g, f.b / g))
                                : std::max(cov(0, 0), cov(1, 1));
  f.slope_sigma_deg = std::sqrt(std::max(0.0, var_g)) / (1 + g * g) * 180 / M_PI;
  f.ok = std::isfinite(f.slope_deg) && std::isfinite(f.rms_m) && std::isfinite(f.slope_sigma_deg);
  return f;
}

Status MapOptions::Validate() const {
  std::ostringstream e;
  if (!(block_size_m > 0 && block_size_m <= 1000)) e << "map.block_size_m must be in (0, 1000], got " << block_size_m;
  for (int l = 0; l < kLevels && e.str().empty(); ++l) {
    const double n = block_size_m / cell_size_m[l];
    if (!(cell_size_m[l] > 0) || std::abs(n - std::round(n)) > 1e-6 || n > 512) {
      e << "map.cell_size_m[" << l << "] must divide map.block_size_m into at most 512 cells, got " << cell_size_m[l];
    } else if (l > 0 && !(cell_size_m[l] > cell_size_m[l - 1])) {
      e << "map.cell_size_m must increase (finest first)";
    }
  }
  if (!e.str().empty()) return Status::Error(e.str());
  if (max_blocks < 9 || max_blocks > 10000000) e << "map.max_blocks must be in [9, 1e7], got " << max_blocks;
  else if (!(stale_after_s > 0 && stale_after_s <= 1e6)) e << "map.stale_after_s must be in (0, 1e6], got " << stale_after_s;
  else if (min_points_per_block < 1) e << "map.min_points_per_block must be >= 1, got " << min_points_per_block;
  else if (!(gate_sigmas > 0)) e << "map.gate_sigmas must be > 0, got " << gate_sigmas;
  else if (!(min_evidence_sigma_m > 0)) e << "map.min_evidence_sigma_m must be > 0, got " << min_evidence_sigma_m;
  else if (!(obstacle_cell_sigma_m > 0)) e << "map.obstacle_cell_sigma_m must be > 0, got " << obstacle_cell_sigma_m;
  else if (!(known_fraction_for_level > 0 && known_fraction_for_level <= 1)) e << "map.known_fraction_for_level must be in (0, 1], got " << known_fraction_for_level;
  else if (!(max_abs_coordinate_m > 0)) e << "map.max_abs_coordinate_m must be > 0";
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

ElevationMap::ElevationMap(const MapOptions& o)
    : options_(o),
      w_min_(static_cast<float>(1.0 / (o.min_evidence_sigma_m * o.min_evidence_sigma_m))) {}

BlockKey ElevationMap::KeyOf(double x, double y) const {
  return {static_cast<int32_t>(std::floor(x / options_.block_size_m)), static_cast<int32_t>(std::floor(y / options_.block_size_m))};
}
Eigen::Vector2d ElevationMap::BlockOrigin(const BlockKey& k) const {
  return {k.x * options_.block_size_m, k.y * options_.block_size_m};
}
Eigen::Vector2d ElevationMap::BlockCentre(const BlockKey& k) const {
  return BlockOrigin(k) + Eigen::Vector2d::Constant(0.5 * options_.block_size_m);
}

const Block* ElevationMap::Find(const BlockKey& k) const {
  const auto it = blocks_.find(k);
  return it == blocks_.end() ? nullptr : it->second.get();
}

std::vector<const Block*> ElevationMap::Blocks() const {
  std::vector<const Block*> out;
  out.reserve(blocks_.size());
  for (const auto& [k, b] : blocks_) out.push_back(b.get());
  return out;
}

size_t ElevationMap::bytes_per_block() const {
  size_t cells = 0;
  for (int l = 0; l < kLevels; ++l) {
    const int n = static_cast<int>(std::lround(options_.block_size_m / options_.cell_size_m[l]));
    cells += static_cast<size_t>(n) * n;
  }
  return sizeof(Block) + cells * (sizeof(MapCell) + sizeof(uint8_t) + sizeof(float)) + cells / 8;
}

int ElevationMap::FirstLevel(float footprint_m) const {
  int l = 0;  // the finest level whose cells are at least the point's pixel (the coarsest at worst)
  while (l < kLevels - 1 && options_.cell_size_m[l] * (1 + 1e-6) < footprint_m) ++l;
  return l;
}

void ElevationMap::AddCell(const Block& b, int level, int idx, double sign, std::array<LevelStats, 4>* q) const {
  const Level& L = b.levels[level];
  const int i = idx % L.n, j = idx / L.n;
  const MapCell& c = L.cells[idx];
  if (L.targets[idx]) {
    int i0, i1, j0, j1;
    QuadSpan(i, L.n, &i0, &i1);
    QuadSpan(j, L.n, &j0, &j1);
    const double f = sign / ((i1 - i0 + 1) * (j1 - j0 + 1));
    for (int qj = j0; qj <= j1; ++qj)
      for (int qi = i0; qi <= i1; ++qi) {
        (*q)[2 * qj + qi].target_count += f * L.targets[idx];
        (*q)[2 * qj + qi].target_quality += f * L.target_quality[idx];
      }
  }
  const double cs = options_.cell_size_m[level];
  const Eigen::Vector2d o = BlockOrigin(b.key);
  if (c.edges) AddEdgesToQuads(*q, i, j, L.n, sign * c.edges);
  if (c.w < w_min_) return;  // unknown or too little evidence
  ApplyDeltaToQuads(*q, i, j, L.n, Contribution(c, sign),
                    o.x() + (i + 0.5) * cs, o.y() + (j + 0.5) * cs);
}

std::array<LevelStats, 4> ElevationMap::RecomputeQuadStats(const Block& b, int level) const {
  std::array<LevelStats, 4> q;
  const Level& L = b.levels[level];
  for (LevelStats& s : q) s.total = 0.25 * L.n * L.n;
  for (int i = 0; i < L.n * L.n; ++i) AddCell(b, level, i, 1.0, &q);
  return q;
}

LevelStats ElevationMap::RecomputeStats(const Block& b, int level) const {
  const auto q = RecomputeQuadStats(b, level);
  LevelStats s = q[0];
  s += q[1];
  s += q[2];
  s += q[3];
  return s;
}

void ElevationMap::ResetBlock(Block* b) {
  for (int l = 0; l < kLevels; ++l) {
    Level& L = b->levels[l];
    L.n = static_cast<int>(std::lround(options_.block_size_m / options_.cell_size_m[l]));
    const size_t n2 = static_cast<size_t>(L.n) * L.n;
    L.cells.assign(n2, MapCell());
    L.targets.assign(n2, 0);
    L.touched.assign((n2 + 63) / 64, 0);
    L.target_quality.assign(n2, 0.0f);
    L.kernel_w = L.kernel_w_var = 0;
    for (LevelStats& q : L.quad) {
      q = LevelStats();
      q.total = 0.25 * static_cast<double>(n2);
    }
  }
  b->chosen_level = kLevels - 1;
  b->max_residual_m.fill(0.0f);
}

void ElevationMap::Link(Block* b) {
  for (int d = 0; d < 8; ++d) {
    const auto it = blocks_.find({b->key.x + kDx[d], b->key.y + kDy[d]});
    Block* nb = it == blocks_.end() ? nullptr : it->second.get();
    b->neighbours[d] = nb;
    if (nb) nb->neighbours[(d + 4) % 8] = b;
  }
}

void ElevationMap::Unlink(Block* b) {
  for (int d = 0; d < 8; ++d) {
    if (b->neighbours[d]) b->neighbours[d]->neighbours[(d + 4) % 8] = nullptr;
    b->neighbours[d] = nullptr;
  }
}

Block* ElevationMap::Touch(Block* b) {
  b->last_access = ++clock_;
  lru_.splice(lru_.begin(), lru_, b->lru);
  return b;
}

Block* ElevationMap::Create(const BlockKey& k, double now_s, InsertStats* stats) {
  std::unique_ptr<Block> blk;
  if (static_cast<int>(blocks_.size()) >= options_.max_blocks) {
    // Recycle the least recently accessed block, unless this batch uses it.
    const BlockKey victim = lru_.back();
    auto it = blocks_.find(victim);
    if (it->second->last_access >= stats_batch_start_) return nullptr;
    blk = std::move(it->second);
    Unlink(blk.get());
    lru_.pop_back();
    blocks_.erase(it);
    if (stats) {
      ++stats->blocks_recycled;
      stats->recycled.push_back(victim);
    }
  } else {
    blk = std::make_unique<Block>();
  }
  blk->key = k;
  ResetBlock(blk.get());
  blk->last_update_s = now_s;
  lru_.push_front(k);
  blk->lru = lru_.begin();
  Block* raw = blk.get();
  blocks_.emplace(k, std::move(blk));
  Link(raw);
  if (stats) ++stats->blocks_created;
  return Touch(raw);
}

void ElevationMap::UpdateChosenLevel(Block* b) {
  int chosen = kLevels - 1;
  for (int l = 0; l < kLevels; ++l) {
    const LevelStats s = b->levels[l].Stats();
    if (s.known >= options_.known_fraction_for_level * s.total) {
      chosen = l;
      break;
    }
  }
  b->chosen_level = chosen;
  // Obstacle height per quadrant: the highest known cell above the block's
  // own plane, over every level (small rocks survive in the finest cells;
  // coarser cells average them away), each cell only where it is precise
  // enough to tell (obstacle_cell_sigma_m).
  const Eigen::Vector2d c = BlockCentre(b->key);
  const PlaneFit f = FitPlane(b->levels[chosen].Stats(), c);
  std::array<float, 4> mr{};
  if (f.ok) {
    const Eigen::Vector2d o = BlockOrigin(b->key);
    for (int l = 0; l < kLevels; ++l) {
      const Level& L = b->levels[l];
      const double cs = options_.cell_size_m[l];
      for (int j = 0; j < L.n; ++j) {
        int j0, j1;
        QuadSpan(j, L.n, &j0, &j1);
        const double y = o.y() + (j + 0.5) * cs - c.y();
        for (int i = 0; i < L.n; ++i) {
          const int idx = j * L.n + i;
          if (!ObstacleGrade(L.cells[idx])) continue;
          const double x = o.x() + (i + 0.5) * cs - c.x();
          const float r = static_cast<float>(L.cells[idx].z - (f.a * x + f.b * y + f.c));
          int i0, i1;
          QuadSpan(i, L.n, &i0, &i1);
          for (int qj = j0; qj <= j1; ++qj)
            for (int qi = i0; qi <= i1; ++qi) mr[2 * qj + qi] = std::max(mr[2 * qj + qi], r);
        }
      }
    }
  }
  b->max_residual_m = mr;
}

StatusOr<InsertStats> ElevationMap::Insert(const PointBatch& batch, double now_s) {
  TD_RETURN_IF_ERROR(options_.Validate());
  InsertStats st;
  st.points_in = batch.points.size();
  stats_batch_start_ = clock_ + 1;
  // 1. Screen points and find the bounding box.
  std::vector<uint32_t> good;
  good.reserve(batch.points.size());
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  const double lim = options_.max_abs_coordinate_m;
  for (size_t k = 0; k < batch.points.size(); ++k) {
    const TerrainPoint& p = batch.points[k];
    if (!p.xyz.allFinite() || !std::isfinite(p.appearance) || !(p.footprint_m >= 0) || !std::isfinite(p.footprint_m)) {
      ++st.rejected_nonfinite;
      continue;
    }
    if (!(p.var_z > 0) || !std::isfinite(p.var_z)) {
      ++st.rejected_variance;
      continue;
    }
    if (std::abs(p.xyz.x()) > lim || std::abs(p.xyz.y()) > lim || std::abs(p.xyz.z()) > 1e5) {
      ++st.rejected_far;
      continue;
    }
    good.push_back(static_cast<uint32_t>(k));
    x0 = std::min<double>(x0, p.xyz.x()); x1 = std::max<double>(x1, p.xyz.x());
    y0 = std::min<double>(y0, p.xyz.y()); y1 = std::max<double>(y1, p.xyz.y());
  }
  if (good.empty()) return st;
  const BlockKey k0 = KeyOf(x0, y0), k1 = KeyOf(x1, y1);
  const int gw = k1.x - k0.x + 1, gh = k1.y - k0.y + 1;
  if (static_cast<double>(gw) * gh > 4e6) {
    return Status::Error("point batch spans " + std::to_string(gw) + " x " + std::to_string(gh) +
                         " blocks (over 4e6): points far apart in one batch");
  }
  // 2. Points per block of the bounding box; prefetch or create the blocks
  // that have enough (the minimum-points rule).
  std::vector<uint32_t> count(static_cast<size_t>(gw) * gh, 0);
  std::vector<uint32_t> cell_of(good.size());
  const double bs = options_.block_size_m;
  std::array<double, kLevels> level_points{};  // points each level will fuse (for the deferral rule below)
  for (size_t g = 0; g < good.size(); ++g) {
    const TerrainPoint& tp = batch.points[good[g]];
    const auto& p = tp.xyz;
    const int bx = std::clamp(static_cast<int>(std::floor(p.x() / bs)) - k0.x, 0, gw - 1);
    const int by = std::clamp(static_cast<int>(std::floor(p.y() / bs)) - k0.y, 0, gh - 1);
    cell_of[g] = static_cast<uint32_t>(by * gw + bx);
    ++count[cell_of[g]];
    if (!tp.edge) ++level_points[FirstLevel(tp.footprint_m)];
  }
  for (int l = 1; l < kLevels; ++l) level_points[l] += level_points[l - 1];
  std::vector<Block*> grid(count.size(), nullptr);
  for (int by = 0; by < gh; ++by)
    for (int bx = 0; bx < gw; ++bx) {
      const size_t gi = static_cast<size_t>(by) * gw + bx;
      if (count[gi] < static_cast<uint32_t>(options_.min_points_per_block)) continue;
      const BlockKey key{k0.x + bx, k0.y + by};
      auto it = blocks_.find(key);
      Block* b = nullptr;
      if (it != blocks_.end()) {
        b = Touch(it->second.get());
        if (now_s - b->last_update_s > options_.stale_after_s) {  // the scene may have changed
          ResetBlock(b);
          ++st.blocks_reset_stale;
        }
      } else {
        b = Create(key, now_s, &st);
      }
      grid[gi] = b;
      if (b) st.modified.push_back(key);
    }
  // 3. Fuse every point into the nearest cell of every level its pixel resolves.
  const float gate2 = static_cast<float>(options_.gate_sigmas * options_.gate_sigmas);
  double inv_cs[kLevels];
  for (int l = 0; l < kLevels; ++l) inv_cs[l] = 1.0 / options_.cell_size_m[l];
  // A level whose cells get at least two points each in this batch on
  // average defers its statistics: a cell's old contribution comes out when
  // the batch first touches it, its final one goes in once after the batch
  // (two updates per touched cell instead of one per point). The sums are
  // the same as updating them on every point: the intermediate values cancel.
  std::array<bool, kLevels> defer{};
  for (int l = 0; l < kLevels; ++l) {
    const double n = std::round(options_.block_size_m / options_.cell_size_m[l]);  // cells per side
    defer[l] = level_points[l] >= 2 * n * n * static_cast<double>(st.modified.size());
  }
  st.deferred_levels = defer;
  for (size_t g = 0; g < good.size(); ++g) {
    Block* b = grid[cell_of[g]];
    if (!b) {
      if (count[cell_of[g]] < static_cast<uint32_t>(options_.min_points_per_block)) ++st.rejected_sparse_block;
      else ++st.rejected_cap;
      continue;
    }
    const TerrainPoint& p = batch.points[good[g]];
    const Eigen::Vector2d o = BlockOrigin(b->key);
    const float wp = 1.0f / p.var_z;
    const int l_first = FirstLevel(p.footprint_m);
    if (p.edge) [[unlikely]] {  // obstacle evidence only: counted, never fused
      for (int l = l_first; l < kLevels; ++l) {
        Level& L = b->levels[l];
        const int i = std::clamp(static_cast<int>((p.xyz.x() - o.x()) * inv_cs[l]), 0, L.n - 1);
        const int j = std::clamp(static_cast<int>((p.xyz.y() - o.y()) * inv_cs[l]), 0, L.n - 1);
        uint8_t& e = L.cells[j * L.n + i].edges;
        if (e == 255) continue;
        ++e;
        AddEdgesToQuads(L.quad, i, j, L.n, 1.0);
      }
      ++st.points_used;
      ++st.edge_points;
      continue;
    }
    // The finest level takes the depth stage's finer read-out when the point has one.
    const bool fine = l_first == 0 && p.var_z_fine > 0 && std::isfinite(p.var_z_fine) && std::isfinite(p.z_fine) &&
                      std::abs(p.z_fine) <= 1e5;
    TerrainPoint pf;
    if (fine) {
      pf = p;
      pf.xyz.z() = p.z_fine;
    }
    for (int l = l_first; l < kLevels; ++l) {
      const bool use_fine = fine && l == 0;
      const TerrainPoint& pl = use_fine ? pf : p;
      const float wl = use_fine ? 1.0f / p.var_z_fine : wp;
      Level& L = b->levels[l];
      const double kernel = use_fine ? p.kernel_fine_m : p.kernel_m;
      if (std::isfinite(kernel) && kernel >= 0) {
        L.kernel_w += wl;
        L.kernel_w_var += wl * kernel * kernel;
      }
      const double cs = options_.cell_size_m[l];
      const int i = std::clamp(static_cast<int>((p.xyz.x() - o.x()) * inv_cs[l]), 0, L.n - 1);
      const int j = std::clamp(static_cast<int>((p.xyz.y() - o.y()) * inv_cs[l]), 0, L.n - 1);
      const int idx = j * L.n + i;
      MapCell& c = L.cells[idx];
      const double x = o.x() + (i + 0.5) * cs, y = o.y() + (j + 0.5) * cs;  // the cell's centre
      uint64_t& word = L.touched[idx >> 6];
      const uint64_t bit = uint64_t{1} << (idx & 63);
      const bool first = !(word & bit);  // the batch's first point in this cell
      word |= bit;
      if (defer[l]) {
        // First touch: the old contribution out (the final one goes in after the batch).
        if (first && c.w >= w_min_) ApplyDeltaToQuads(L.quad, i, j, L.n, Contribution(c, -1.0), x, y);
        Fuse(pl, wl, gate2, first, &c, l == 0 ? &st.cells_reset : nullptr);
        continue;
      }
      const MapCell old = c;
      Fuse(pl, wl, gate2, first, &c, l == 0 ? &st.cells_reset : nullptr);
      // Statistics: the cell's old contribution out, the new one in (known
      // cells only), as one difference.
      const double k0 = old.w >= w_min_, k1 = c.w >= w_min_;
      if (k0 + k1 == 0) continue;
      ApplyDeltaToQuads(L.quad, i, j, L.n, Contribution(c, k1) + Contribution(old, -k0), x, y);
    }
    ++st.points_used;
  }
  for (const BlockKey& k : st.modified) {
    Block* b = blocks_.find(k)->second.get();
    // The deferred levels' touched cells: their final contributions in.
    const Eigen::Vector2d o = BlockOrigin(k);
    for (int l = 0; l < kLevels; ++l) {
      Level& L = b->levels[l];
      if (!defer[l]) {
        std::fill(L.touched.begin(), L.touched.end(), 0);
        continue;
      }
      const double cs = options_.cell_size_m[l];
      for (size_t wi = 0; wi < L.touched.size(); ++wi) {
        for (uint64_t word = L.touched[wi]; word; word &= word - 1) {
          const int idx = static_cast<int>(64 * wi) + __builtin_ctzll(word);
          const MapCell& c = L.cells[idx];
          if (c.w < w_min_) continue;
          const int i = idx % L.n, j = idx / L.n;
          ApplyDeltaToQuads(L.quad, i, j, L.n, Contribution(c, 1.0), o.x() + (i + 0.5) * cs, o.y() + (j + 0.5) * cs);
        }
        L.touched[wi] = 0;
      }
    }
    b->last_update_s = now_s;
    UpdateChosenLevel(b);
  }
  return st;
}

void ElevationMap::AddTargetDetection(const Eigen::Vector2d& xy, float quality) {
  auto it = blocks_.find(KeyOf(xy.x(), xy.y()));
  if (it == blocks_.end() || !std::isfinite(quality)) return;
  Block* b = Touch(it->second.get());
  const Eigen::Vector2d o = BlockOrigin(b->key);
  for (int l = 0; l < kLevels; ++l) {
    Level& L = b->levels[l];
    const double cs = options_.cell_size_m[l];
    const int idx = std::clamp(static_cast<int>((xy.y() - o.y()) / cs), 0, L.n - 1) * L.n +
                    std::clamp(static_cast<int>((xy.x() - o.x()) / cs), 0, L.n - 1);
    AddCell(*b, l, idx, -1.0, &L.quad);
    if (L.targets[idx] < 255) {
      ++L.targets[idx];
      L.target_quality[idx] += quality;
    }
    AddCell(*b, l, idx, 1.0, &L.quad);
  }
}

ElevationMap::CellValue ElevationMap::Cell(double x, double y, int level) const {
  CellValue v;
  const Block* b = Find(KeyOf(x, y));
  if (!b) return v;
  const Level& L = b->levels[level];
  const Eigen::Vector2d o = BlockOrigin(b->key);
  const double cs = options_.cell_size_m[level];
  const int idx = std::clamp(static_cast<int>((y - o.y()) / cs), 0, L.n - 1) * L.n +
                  std::clamp(static_cast<int>((x - o.x()) / cs), 0, L.n - 1);
  const MapCell& c = L.cells[idx];
  v.known = c.w >= w_min_;
  v.z = c.z;
  v.var = c.w > 0 ? 1.0f / c.w : std::numeric_limits<float>::infinity();
  v.a = c.a;
  return v;
}

void ElevationMap::Clear() {
  blocks_.clear();
  lru_.clear();
  clock_ = 0;
}

Block* ElevationMap::CreateBlockForLoad(const BlockKey& k, double last_update_s) {
  stats_batch_start_ = clock_ + 1;
  Block* b = Create(k, last_update_s, nullptr);
  return b;
}

void ElevationMap::FinishLoad() {
  for (auto& [k, b] : blocks_) {
    for (int l = 0; l < kLevels; ++l) b->levels[l].quad = RecomputeQuadStats(*b, l);
    UpdateChosenLevel(b.get());
  }
}

}  // namespace touchdown::map
