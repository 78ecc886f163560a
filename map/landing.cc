#include "map/landing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <sstream>

namespace touchdown::map {
namespace {
int64_t Pack(const BlockKey& k) { return (static_cast<int64_t>(k.x) << 32) | static_cast<uint32_t>(k.y); }
BlockKey Unpack(int64_t p) { return {static_cast<int32_t>(p >> 32), static_cast<int32_t>(p & 0xffffffff)}; }

// Sliding max over windows of `len` elements along a line (monotonic deque):
// out[s] = max(in[s .. s + len - 1]) for s in [0, n - len], O(1) per element.
void SlidingMax(const float* in, float* out, int n, int stride, int len) {
  std::deque<int> dq;
  for (int j = 0; j < n; ++j) {
    while (!dq.empty() && in[dq.back() * stride] <= in[j * stride]) dq.pop_back();
    dq.push_back(j);
    const int s = j - len + 1;
    if (s < 0) continue;
    while (dq.front() < s) dq.pop_front();
    out[s * stride] = in[dq.front() * stride];
  }
}
}  // namespace

Status LandingCriteria::Validate() const {
  std::ostringstream e;
  if (site_radius_blocks < 0 || site_radius_blocks > 50) e << "landing.site_radius_blocks must be in [0, 50], got " << site_radius_blocks;
  else if (!(max_slope_deg > 0 && max_slope_deg < 90)) e << "landing.max_slope_deg must be in (0, 90), got " << max_slope_deg;
  else if (!(max_rms_m > 0 && max_rms_m <= 100)) e << "landing.max_rms_m must be in (0, 100], got " << max_rms_m;
  else if (!(max_obstacle_m > 0 && max_obstacle_m <= 100)) e << "landing.max_obstacle_m must be in (0, 100], got " << max_obstacle_m;
  else if (!(max_unknown_fraction >= 0 && max_unknown_fraction <= 1)) e << "landing.max_unknown_fraction must be in [0, 1]";
  else if (!(min_fine_known_fraction >= 0 && min_fine_known_fraction <= 1)) {
    e << "landing.min_fine_known_fraction must be in [0, 1], got " << min_fine_known_fraction;
  }
  else if (!(slope_margin_sigmas >= 0 && slope_margin_sigmas <= 10)) e << "landing.slope_margin_sigmas must be in [0, 10], got " << slope_margin_sigmas;
  else if (!(obstacle_margin_sigmas >= 0 && obstacle_margin_sigmas <= 10)) {
    e << "landing.obstacle_margin_sigmas must be in [0, 10], got " << obstacle_margin_sigmas;
  }
  else if (!(obstacle_min_radius_m >= 0 && obstacle_min_radius_m <= 100)) {
    e << "landing.obstacle_min_radius_m must be in [0, 100] (0: off), got " << obstacle_min_radius_m;
  }
  else if (!(error_correlation_m >= 0 && error_correlation_m <= 100)) e << "landing.error_correlation_m must be in [0, 100], got " << error_correlation_m;
  else if (!(w_slope >= 0 && w_rms >= 0 && w_unknown >= 0 && w_appearance >= 0 && w_appearance_var >= 0 && w_target >= 0 && w_obstacle >= 0)) {
    e << "landing weights must be >= 0";
  }
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

double ObstacleReadFraction(double kernel_m, double radius_m) {
  if (!(kernel_m >= 0) || !(radius_m > 0)) return 0;
  const double q = kernel_m / radius_m;
  if (q < 1e-3) return 1;
  // Midpoint rule in u = r^2 (the Gaussian's weight r dr / q^2 = du / 2 q^2)
  // on 256 steps over u in [0, min(1, 40 q^2)] (the weight beyond is under
  // e^-20): within 1e-4 of the integral.
  constexpr int kSteps = 256;
  const double top = std::min(1.0, 40 * q * q), du = top / kSteps;
  double sum = 0;
  for (int k = 0; k < kSteps; ++k) {
    const double u = (k + 0.5) * du;
    sum += std::sqrt(1 - u) * std::exp(-u / (2 * q * q));
  }
  return sum * du / (2 * q * q);
}

LandingScorer::LandingScorer(const ElevationMap& map, const LandingCriteria& criteria) : map_(map), criteria_(criteria) {}

bool LandingScorer::Vouches(const Block& b) const {
  const LevelStats fine = b.levels[0].Stats();
  return fine.known >= criteria_.min_fine_known_fraction * fine.total;
}

LevelStats LandingScorer::QuadStats(const Block& b, int quadrant) const {
  const LevelStats& s = b.levels[b.chosen_level].quad[quadrant];
  if (Vouches(b)) return s;
  LevelStats unknown;
  unknown.total = s.total;
  unknown.edges = s.edges;
  return unknown;
}

SiteQuality LandingScorer::Score(const LevelStats& s, const LevelStats* cross, const Eigen::Vector2d& centre,
                                 double site_area_m2, bool complete, PlaneFit* site_plane) const {
  SiteQuality q;
  q.complete = complete;
  q.unknown_fraction = s.total > 0 ? 1.0 - s.known / s.total : 1.0;
  const LandingCriteria& c = criteria_;
  // Correlated errors: the map fuses every point as independent, so its
  // sigma is that of (points) samples. One reference's errors are shared
  // over error_correlation_m, leaving (known area / L^2) independent ones
  // per reference, and the references' errors are independent of each
  // other's. The sigma grows by the square root of the ratio: L times the
  // square root of the points per square metre per reference (each known
  // cell counts the batches, one per reference, that fused into it).
  auto correlated_sigma = [&](const PlaneFit& f, const LevelStats& st, double area) {
    const double known_area = st.total > 0 ? area * st.known / st.total : 0;
    const double references = st.known > 0 ? std::max(1.0, st.batches / st.known) : 1.0;
    const double inflate = known_area > 0 && st.points > 0
                               ? std::max(1.0, c.error_correlation_m * std::sqrt(st.points / (known_area * references)))
                               : 1.0;
    // The references' tilt errors, independent of each other: averaged over the references here.
    return std::hypot(f.slope_sigma_deg * inflate, pose_tilt_sigma_deg_ / std::sqrt(references));
  };
  PlaneFit f = FitPlane(s, centre);
  if (site_plane) *site_plane = f;
  if (f.ok) {
    q.slope_deg = f.slope_deg;
    q.slope_sigma_deg = correlated_sigma(f, s, site_area_m2);
    q.rms_m = f.terrain_rms_m;
    q.elevation_m = f.c;
    if (cross) {
      const PlaneFit fc = FitPlane(*cross, centre);
      f.ok = fc.ok;
      // The worse of the two (the cross, the smaller, has the larger sigma).
      q.slope_deg = std::max(q.slope_deg, fc.slope_deg);
      q.slope_sigma_deg = std::max(q.slope_sigma_deg, correlated_sigma(fc, *cross, 0.75 * site_area_m2));
      q.rms_m = std::max(q.rms_m, fc.terrain_rms_m);
    }
  }
  if (s.known > 0) {
    q.appearance_mean = s.a / s.known;
    q.appearance_var = std::max(0.0, s.aa / s.known - q.appearance_mean * q.appearance_mean);
  }
  q.target_count = s.target_count;
  q.target_quality = s.target_count > 0 ? s.target_quality / s.target_count : 1.0;
  const double app_diff = std::abs(q.appearance_mean - c.desired_appearance);
  q.score = c.w_slope * q.slope_deg + c.w_rms * q.rms_m + c.w_unknown * q.unknown_fraction + c.w_appearance * app_diff +
            c.w_appearance_var * q.appearance_var + c.w_target * q.target_quality;
  q.edge_cells = s.edges;
  q.candidate = complete && f.ok && s.edges < 1e-9 && q.slope_deg + c.slope_margin_sigmas * q.slope_sigma_deg <= c.max_slope_deg &&
                q.rms_m <= c.max_rms_m &&
                q.unknown_fraction <= c.max_unknown_fraction && app_diff <= c.max_appearance_diff &&
                q.appearance_var <= c.max_appearance_var;
  return q;
}

void LandingScorer::SetObstacle(const Obstacle& o, SiteQuality* q) const {
  q->obstacle_m = o.height;
  q->obstacle_sigma_m = o.sigma;
  q->obstacle_bound_m = o.bound;
  q->score += criteria_.w_obstacle * std::max(0.0, o.height);
  q->obstacle_unseen_fraction = o.unseen_fraction;
  q->obstacle_resolved_m = o.resolved_bound;
  q->obstacle_kernel_m = o.kernel;
  q->candidate = q->candidate && o.bound <= criteria_.max_obstacle_m && o.unseen_fraction <= criteria_.max_unknown_fraction;
  q->obstacle_unresolved_fraction = o.unresolved_fraction;
  q->resolved = q->candidate && o.resolved_bound <= criteria_.max_obstacle_m &&
                o.unresolved_fraction <= criteria_.max_unknown_fraction;
}

void LandingScorer::SetCandidate(const BlockKey& k, const SiteQuality& q) {
  auto it = queued_score_.find(k);
  if (it != queued_score_.end()) {  // updated in place: out with the old entry
    queue_.erase({it->second, Pack(k)});
    queued_score_.erase(it);
  }
  if (q.candidate) {
    queue_.insert({q.score, Pack(k)});
    queued_score_[k] = q.score;
  }
}

LandingScorer::Obstacle LandingScorer::SiteObstacle(const BlockKey& k, const PlaneFit& plane) const {
  Obstacle top;
  if (!plane.ok) return top;
  const double ks = criteria_.obstacle_margin_sigmas;
  const MapOptions& mo = map_.options();
  const double half = SiteHalfWidth() * 0.5 * mo.block_size_m;
  const double r2 = half * half * (1 + 1e-9);
  const Eigen::Vector2d c = map_.BlockCentre(k);
  const double eps = 1e-9;
  const int r = criteria_.site_radius_blocks;
  const double cs0 = mo.cell_size_m[0];
  // Every finest-level cell centre of the disc is judged by the finest
  // level whose cell there is precise enough (ElevationMap::ObstacleGrade:
  // small rocks survive in the finest cells, coarser cells average them
  // away, and stand in only where the finer are noise); where none is, the
  // ground is unseen.
  // A cell resolves its position when a narrowest obstacle reads at least
  // half its height through the cell's kernel: below that, a limit-height
  // obstacle reads within about the noise of the cells that count at all
  // (obstacle_cell_sigma_m), so the cell shows neither it nor its absence.
  // Such positions count, with the unseen, towards max_unknown_fraction of
  // the resolved test (the seed's allowance for ground the map has not
  // judged); a position that resolves must be within the limit.
  constexpr double kMinResolvingFraction = 0.5;
  double disc_cells = 0, seen_cells = 0, resolved_cells = 0;
  const int n0 = static_cast<int>(std::lround(mo.block_size_m / cs0));  // finest cells a block side
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const BlockKey bk{k.x + dx, k.y + dy};
      const Block* b = map_.Find(bk);
      const Eigen::Vector2d o = map_.BlockOrigin(bk);
      // Each level's kernel here and the fraction of a narrowest obstacle's height it reads (0: unknown).
      std::array<double, kLevels> kernel{}, read{};
      for (int l = 0; b && l < kLevels; ++l) {
        kernel[l] = b->levels[l].KernelSigma(mo.cell_size_m[l]);
        // Off (radius 0): every obstacle-grade cell reads an obstacle's full height.
        read[l] = criteria_.obstacle_min_radius_m <= 0 ? 1.0
                  : std::isfinite(kernel[l])         ? ObstacleReadFraction(kernel[l], criteria_.obstacle_min_radius_m)
                                                     : 0.0;
      }
      const int i0 = std::max(0, static_cast<int>(std::ceil((c.x() - half - o.x()) / cs0 - 0.5 - eps)));
      const int i1 = std::min(n0 - 1, static_cast<int>(std::floor((c.x() + half - o.x()) / cs0 - 0.5 + eps)));
      const int j0 = std::max(0, static_cast<int>(std::ceil((c.y() - half - o.y()) / cs0 - 0.5 - eps)));
      const int j1 = std::min(n0 - 1, static_cast<int>(std::floor((c.y() + half - o.y()) / cs0 - 0.5 + eps)));
      for (int j = j0; j <= j1; ++j) {
        const double y0 = o.y() + (j + 0.5) * cs0 - c.y();
        for (int i = i0; i <= i1; ++i) {
          const double x0 = o.x() + (i + 0.5) * cs0 - c.x();
          if (x0 * x0 + y0 * y0 > r2) continue;  // the disc the vehicle needs
          disc_cells += 1;
          if (!b) continue;
          for (int l = 0; l < kLevels; ++l) {
            const Level& L = b->levels[l];
            const double cs = mo.cell_size_m[l];
            const int ratio = static_cast<int>(std::lround(cs / cs0)), ci = i / ratio, cj = j / ratio;
            const MapCell& cell = L.cells[cj * L.n + ci];
            if (!map_.ObstacleGrade(cell)) continue;
            seen_cells += 1;
            // Heights at the deciding cell's own centre, above the site's plane.
            const double x = o.x() + (ci + 0.5) * cs - c.x(), y = o.y() + (cj + 0.5) * cs - c.y();
            const double h = cell.z - (plane.a * x + plane.b * y + plane.c), sg = CellSigma(cell);
            if (h > top.height) {
              top.height = h;
              top.sigma = sg;
            }
            top.bound = std::max(top.bound, h + ks * sg);
            // What a narrowest obstacle reading this high could be (unknown kernels resolve nothing).
            if (read[l] >= kMinResolvingFraction) {
              resolved_cells += 1;
              top.resolved_bound = std::max(top.resolved_bound, std::max(0.0, h + ks * sg) / read[l]);
            }
            top.kernel = std::max(top.kernel, std::isfinite(kernel[l]) ? kernel[l] : INFINITY);
            break;
          }
        }
      }
    }
  top.unseen_fraction = disc_cells > 0 ? 1.0 - seen_cells / disc_cells : 1.0;
  top.unresolved_fraction = disc_cells > 0 ? 1.0 - resolved_cells / disc_cells : 1.0;
  return top;
}

int LandingScorer::SiteHalfWidth() const { return std::max(1, 2 * criteria_.site_radius_blocks); }

void LandingScorer::Rescore(int kx0, int ky0, int kx1, int ky1) {
  const int r = criteria_.site_radius_blocks, hw = SiteHalfWidth();
  // Blocks that feed the sites: [kx0 - r, kx1 + r] x [ky0 - r, ky1 + r], on a
  // grid of half-block quadrants (2w x 2h).
  const int ox = kx0 - r, oy = ky0 - r;
  const int w = 2 * (kx1 - kx0 + 1 + 2 * r), h = 2 * (ky1 - ky0 + 1 + 2 * r);
  // Integral image of the chosen-level quadrant statistics (and presence).
  std::vector<LevelStats> ii(static_cast<size_t>(w + 1) * (h + 1));
  std::vector<int> present(static_cast<size_t>(w + 1) * (h + 1), 0);
  std::vector<float> resid(static_cast<size_t>(w) * h, 0.0f), tmp(resid.size()), rmax(resid.size());
  auto at = [&](int x, int y) -> size_t { return static_cast<size_t>(y) * (w + 1) + x; };
  const int bw = w / 2, bh = h / 2;
  std::vector<const Block*> blocks(static_cast<size_t>(bw) * bh);
  for (int by = 0; by < bh; ++by)
    for (int bx = 0; bx < bw; ++bx) blocks[static_cast<size_t>(by) * bw + bx] = map_.Find({ox + bx, oy + by});
  for (int y = 0; y < h; ++y) {
    LevelStats row;
    int row_present = 0;
    for (int x = 0; x < w; ++x) {
      const Block* b = blocks[static_cast<size_t>(y / 2) * bw + x / 2];
      if (b) {
        const int q = 2 * (y % 2) + x % 2;
        row += QuadStats(*b, q);
        ++row_present;
        resid[static_cast<size_t>(y) * w + x] = b->max_residual_m[q];
      }
      ii[at(x + 1, y + 1)] = ii[at(x + 1, y)];
      ii[at(x + 1, y + 1)] += row;
      present[at(x + 1, y + 1)] = present[at(x + 1, y)] + row_present;
    }
  }
  // Sliding max of the obstacle height over the site windows (rows, then
  // columns): rmax[s] = max over the 2hw x 2hw window starting at s.
  const int len = 2 * hw;
  for (int y = 0; y < h; ++y) SlidingMax(&resid[static_cast<size_t>(y) * w], &tmp[static_cast<size_t>(y) * w], w, 1, len);
  for (int x = 0; x + len <= w; ++x) SlidingMax(&tmp[x], &rmax[x], h, w, len);
  const int site_quads = len * len;
  for (int ky = ky0; ky <= ky1; ++ky)
    for (int kx = kx0; kx <= kx1; ++kx) {
      const BlockKey k{kx, ky};
      if (!map_.Find(k)) continue;
      // The site: a square of 2hw quadrants a side centred on the block's
      // centre (a quadrant corner), in region coordinates [xa, xb) x [ya, yb).
      const int xa = 2 * (kx - ox) + 1 - hw, xb = xa + len, ya = 2 * (ky - oy) + 1 - hw, yb = ya + len;
      auto rect = [&](int a0, int a1, int b0, int b1) {  // [a0, a1) x [b0, b1)
        LevelStats s = ii[at(a1, b1)];
        s -= ii[at(a0, b1)];
        s -= ii[at(a1, b0)];
        s += ii[at(a0, b0)];
        return s;
      };
      const LevelStats square = rect(xa, xb, ya, yb);
      // The cross: the square less its four corner windows of hw / 2
      // quadrants (the square's inscribed disc, roughly): the strips
      // through the centre, their shared middle counted once.
      const int c = hw / 2;
      LevelStats cross = rect(xa, xb, ya + c, yb - c);
      cross += rect(xa + c, xb - c, ya, yb);
      cross -= rect(xa + c, xb - c, ya + c, yb - c);
      const int n = present[at(xb, yb)] - present[at(xa, yb)] - present[at(xb, ya)] + present[at(xa, ya)];
      const Eigen::Vector2d centre = map_.BlockCentre(k);
      // Obstacle height for the score: the highest cell above its own
      // block's plane, over the site (sliding max, O(1)).
      PlaneFit fs;  // the square's plane
      const double side_m = len * 0.5 * map_.options().block_size_m;
      SiteQuality q = Score(square, c > 0 ? &cross : nullptr, centre, side_m * side_m, n == site_quads, &fs);
      if (!q.candidate) {
        const double h = rmax[static_cast<size_t>(ya) * w + xa];
        SetObstacle({h, 0, h, 0, h, 0, 1}, &q);
      } else {
        // A site that passes every other test is judged by its disc's cells:
        // their height above the site's own plane, as the truth is (a
        // block's plane fits a step that splits the block, and hides it),
        // and how much of the disc they see precisely enough to judge.
        SetObstacle(SiteObstacle(k, fs), &q);
      }
      quality_[k] = q;
      SetCandidate(k, q);
    }
}

void LandingScorer::Update(const InsertStats& insert) {
  for (const BlockKey& k : insert.recycled) {
    quality_.erase(k);
    SetCandidate(k, SiteQuality());
  }
  if (insert.modified.empty()) return;
  int x0 = insert.modified[0].x, x1 = x0, y0 = insert.modified[0].y, y1 = y0;
  for (const BlockKey& k : insert.modified) {
    x0 = std::min(x0, k.x); x1 = std::max(x1, k.x);
    y0 = std::min(y0, k.y); y1 = std::max(y1, k.y);
  }
  // Every block whose site contains a modified block.
  const int r = criteria_.site_radius_blocks;
  Rescore(x0 - r, y0 - r, x1 + r, y1 + r);
}

void LandingScorer::SetPoseTiltSigma(double deg) {
  if (!(deg >= 0) || !std::isfinite(deg)) return;  // never a NaN into the scores
  pose_tilt_sigma_deg_ = deg;
  const double was = scored_tilt_sigma_deg_;
  if (std::abs(deg - was) > 0.2 * std::max(was, 1e-3)) UpdateAll();
}

void LandingScorer::UpdateAll() {
  scored_tilt_sigma_deg_ = pose_tilt_sigma_deg_;
  const auto blocks = map_.Blocks();
  quality_.clear();
  queue_.clear();
  queued_score_.clear();
  // Tile by tile (64 x 64 blocks), each tile over its own blocks' extent:
  // the work and the buffers follow the block count, never the bounding
  // box (two blocks 10^6 m apart are two small rescorings, not 10^10 cells).
  constexpr int kTileShift = 6;
  std::map<std::pair<int, int>, std::array<int, 4>> tiles;  // x0, y0, x1, y1
  for (const Block* b : blocks) {
    const std::pair<int, int> t{b->key.x >> kTileShift, b->key.y >> kTileShift};
    auto [it, fresh] = tiles.try_emplace(t, std::array<int, 4>{b->key.x, b->key.y, b->key.x, b->key.y});
    if (fresh) continue;
    std::array<int, 4>& e = it->second;
    e = {std::min(e[0], b->key.x), std::min(e[1], b->key.y), std::max(e[2], b->key.x), std::max(e[3], b->key.y)};
  }
  for (const auto& [t, e] : tiles) Rescore(e[0], e[1], e[2], e[3]);
}

const SiteQuality* LandingScorer::Quality(const BlockKey& k) const {
  const auto it = quality_.find(k);
  return it == quality_.end() ? nullptr : &it->second;
}

std::vector<LandingScorer::Candidate> LandingScorer::Candidates() const {
  std::vector<Candidate> out;
  for (const auto& [score, key] : queue_) out.push_back({Unpack(key), score});
  return out;
}

std::optional<LandingScorer::Candidate> LandingScorer::BestNear(const Eigen::Vector2d& xy, double max_distance_m) const {
  for (const auto& [score, key] : queue_) {
    const BlockKey k = Unpack(key);
    if ((map_.BlockCentre(k) - xy).norm() <= max_distance_m) return Candidate{k, score};
  }
  return std::nullopt;
}

LevelStats LandingScorer::SiteStatsBruteForce(const BlockKey& k, bool cross) const {
  // Independently of the quadrant bookkeeping: every chosen-level cell of
  // the blocks around, weighted by the fraction of its area inside the site
  // square (less its corners for the cross).
  LevelStats s;
  const MapOptions& mo = map_.options();
  const double half = SiteHalfWidth() * 0.5 * mo.block_size_m;  // hw quadrants of half a block
  const double corner = cross ? SiteHalfWidth() / 2 * 0.5 * mo.block_size_m : 0.0;
  const Eigen::Vector2d c = map_.BlockCentre(k);
  const double wx0 = c.x() - half, wx1 = c.x() + half, wy0 = c.y() - half, wy1 = c.y() + half;
  const float w_min = map_.min_known_weight();
  auto overlap = [](double a0, double a1, double b0, double b1) { return std::max(0.0, std::min(a1, b1) - std::max(a0, b0)); };
  const int r = criteria_.site_radius_blocks + 1;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const Block* b = map_.Find({k.x + dx, k.y + dy});
      if (!b) continue;
      const Level& L = b->levels[b->chosen_level];
      const double cs = mo.cell_size_m[b->chosen_level];
      const bool vouches = Vouches(*b);
      const Eigen::Vector2d o = map_.BlockOrigin(b->key);
      for (int j = 0; j < L.n; ++j)
        for (int i = 0; i < L.n; ++i) {
          const double x0 = o.x() + i * cs, y0 = o.y() + j * cs;
          double area = overlap(x0, x0 + cs, wx0, wx1) * overlap(y0, y0 + cs, wy0, wy1);
          if (corner > 0) {
            const double ox = overlap(x0, x0 + cs, wx0, wx0 + corner) + overlap(x0, x0 + cs, wx1 - corner, wx1);
            const double oy = overlap(y0, y0 + cs, wy0, wy0 + corner) + overlap(y0, y0 + cs, wy1 - corner, wy1);
            area -= ox * oy;
          }
          const double f = area / (cs * cs);
          if (f <= 0) continue;
          const int idx = j * L.n + i;
          s.total += f;
          const MapCell& cell = L.cells[idx];
          s.edges += f * cell.edges;
          if (!vouches) continue;
          s.target_count += f * L.targets[idx];
          s.target_quality += f * L.target_quality[idx];
          if (cell.w < w_min) continue;
          const double x = x0 + 0.5 * cs, y = y0 + 0.5 * cs, z = cell.z, a = cell.a, sw = f * cell.w;
          s.known += f;
          s.w += sw; s.wx += sw * x; s.wy += sw * y; s.wz += sw * z;
          s.wxx += sw * x * x; s.wxy += sw * x * y; s.wxz += sw * x * z; s.wyy += sw * y * y; s.wyz += sw * y * z;
          s.wzz += sw * z * z; s.a += f * a; s.aa += f * a * a; s.points += f * cell.points; s.batches += f * cell.batches;
        }
    }
  return s;
}

}  // namespace touchdown::map
