#include "map/landing.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <sstream>

namespace touchdown::map {
namespace {
int64_t Pack(const BlockKey& k) { return (static_cast<int64_t>(k.x) << 32) | static_cast<uint32_t>(k.y); }
BlockKey Unpack(int64_t p) { return {static_cast<int32_t>(p >> 32), static_cast<int32_t>(p & 0xffffffff)}; }

// Sliding max of radius r along a line (monotonic deque): O(1) per element.
void SlidingMax(const float* in, float* out, int n, int stride, int r) {
  std::deque<int> dq;
  for (int i = 0, j = 0; i < n; ++i) {
    // Window for output i: [i - r, i + r]; push up to i + r.
    for (; j <= std::min(n - 1, i + r); ++j) {
      while (!dq.empty() && in[dq.back() * stride] <= in[j * stride]) dq.pop_back();
      dq.push_back(j);
    }
    while (dq.front() < i - r) dq.pop_front();
    out[i * stride] = in[dq.front() * stride];
  }
}
}  // namespace

Status LandingCriteria::Validate() const {
  std::ostringstream e;
  if (site_radius_blocks < 0 || site_radius_blocks > 50) e << "landing.site_radius_blocks must be in [0, 50], got " << site_radius_blocks;
  else if (!(max_slope_deg > 0 && max_slope_deg < 90)) e << "landing.max_slope_deg must be in (0, 90), got " << max_slope_deg;
  else if (!(max_rms_m > 0)) e << "landing.max_rms_m must be > 0";
  else if (!(max_obstacle_m > 0)) e << "landing.max_obstacle_m must be > 0";
  else if (!(max_unknown_fraction >= 0 && max_unknown_fraction <= 1)) e << "landing.max_unknown_fraction must be in [0, 1]";
  else if (!(w_slope >= 0 && w_rms >= 0 && w_unknown >= 0 && w_appearance >= 0 && w_appearance_var >= 0 && w_target >= 0 && w_obstacle >= 0)) {
    e << "landing weights must be >= 0";
  }
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

LandingScorer::LandingScorer(const ElevationMap& map, const LandingCriteria& criteria) : map_(map), criteria_(criteria) {}

SiteQuality LandingScorer::Score(const LevelStats& s, const LevelStats* quadrants, int n_quadrants, double obstacle,
                                 const Eigen::Vector2d& centre, bool complete) const {
  SiteQuality q;
  q.complete = complete;
  q.unknown_fraction = s.total > 0 ? 1.0 - s.known / s.total : 1.0;
  PlaneFit f = FitPlane(s, centre);
  if (f.ok) {
    q.site_slope_deg = q.slope_deg = f.slope_deg;
    q.site_rms_m = q.rms_m = f.terrain_rms_m;
    q.elevation_m = f.c;
    for (int k = 0; k < n_quadrants; ++k) {
      const PlaneFit fq = FitPlane(quadrants[k], centre);
      if (!fq.ok) {
        f.ok = false;
        break;
      }
      q.slope_deg = std::max(q.slope_deg, fq.slope_deg);
      q.rms_m = std::max(q.rms_m, fq.terrain_rms_m);
    }
  }
  if (s.known > 0) {
    q.appearance_mean = s.a / s.known;
    q.appearance_var = std::max(0.0, s.aa / s.known - q.appearance_mean * q.appearance_mean);
  }
  q.target_count = s.target_count;
  q.target_quality = s.target_count > 0 ? s.target_quality / s.target_count : 1.0;
  q.obstacle_m = obstacle;
  const LandingCriteria& c = criteria_;
  const double app_diff = std::abs(q.appearance_mean - c.desired_appearance);
  q.score = c.w_slope * q.slope_deg + c.w_rms * q.rms_m + c.w_unknown * q.unknown_fraction + c.w_appearance * app_diff +
            c.w_appearance_var * q.appearance_var + c.w_target * q.target_quality + c.w_obstacle * std::max(0.0, q.obstacle_m);
  q.candidate = complete && f.ok && q.slope_deg <= c.max_slope_deg && q.rms_m <= c.max_rms_m &&
                q.obstacle_m <= c.max_obstacle_m && q.unknown_fraction <= c.max_unknown_fraction &&
                app_diff <= c.max_appearance_diff && q.appearance_var <= c.max_appearance_var;
  return q;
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

void LandingScorer::Rescore(int kx0, int ky0, int kx1, int ky1) {
  const int r = criteria_.site_radius_blocks;
  // Region whose blocks feed the sites: [kx0 - r, kx1 + r] x [ky0 - r, ky1 + r].
  const int ox = kx0 - r, oy = ky0 - r;
  const int w = kx1 - kx0 + 1 + 2 * r, h = ky1 - ky0 + 1 + 2 * r;
  // Integral image of the chosen-level statistics (and block presence).
  std::vector<LevelStats> ii(static_cast<size_t>(w + 1) * (h + 1));
  std::vector<int> present(static_cast<size_t>(w + 1) * (h + 1), 0);
  std::vector<float> resid(static_cast<size_t>(w) * h, 0.0f), tmp(resid.size()), rmax(resid.size());
  auto at = [&](int x, int y) -> size_t { return static_cast<size_t>(y) * (w + 1) + x; };
  for (int y = 0; y < h; ++y) {
    LevelStats row;
    int row_present = 0;
    for (int x = 0; x < w; ++x) {
      const Block* b = map_.Find({ox + x, oy + y});
      if (b) {
        row += b->levels[b->chosen_level].stats;
        ++row_present;
        resid[static_cast<size_t>(y) * w + x] = b->max_residual_m;
      }
      ii[at(x + 1, y + 1)] = ii[at(x + 1, y)];
      ii[at(x + 1, y + 1)] += row;
      present[at(x + 1, y + 1)] = present[at(x + 1, y)] + row_present;
    }
  }
  // Sliding max of the obstacle height over the site (rows, then columns).
  for (int y = 0; y < h; ++y) SlidingMax(&resid[static_cast<size_t>(y) * w], &tmp[static_cast<size_t>(y) * w], w, 1, r);
  for (int x = 0; x < w; ++x) SlidingMax(&tmp[x], &rmax[x], h, w, r);
  const int site_blocks = (2 * r + 1) * (2 * r + 1);
  for (int ky = ky0; ky <= ky1; ++ky)
    for (int kx = kx0; kx <= kx1; ++kx) {
      const BlockKey k{kx, ky};
      if (!map_.Find(k)) continue;
      // Site rectangle in region coordinates: [x - r, x + r].
      const int xa = kx - ox - r, xb = kx - ox + r + 1, ya = ky - oy - r, yb = ky - oy + r + 1;
      auto rect = [&](int a0, int a1, int b0, int b1) {  // [a0, a1) x [b0, b1)
        LevelStats s = ii[at(a1, b1)];
        s -= ii[at(a0, b1)];
        s -= ii[at(a1, b0)];
        s += ii[at(a0, b0)];
        return s;
      };
      const LevelStats s = rect(xa, xb, ya, yb);
      const int n = present[at(xb, yb)] - present[at(xa, yb)] - present[at(xb, ya)] + present[at(xa, ya)];
      // Quadrant windows of 2x2 blocks holding this block (r >= 1).
      LevelStats quad[4];
      int nq = 0;
      if (r >= 1) {
        const int cx = kx - ox, cy = ky - oy;
        quad[nq++] = rect(cx - 1, cx + 1, cy - 1, cy + 1);
        quad[nq++] = rect(cx, cx + 2, cy - 1, cy + 1);
        quad[nq++] = rect(cx - 1, cx + 1, cy, cy + 2);
        quad[nq++] = rect(cx, cx + 2, cy, cy + 2);
      }
      const SiteQuality q = Score(s, quad, nq, rmax[static_cast<size_t>(ky - oy) * w + (kx - ox)], map_.BlockCentre(k), n == site_blocks);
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

void LandingScorer::UpdateAll() {
  const auto blocks = map_.Blocks();
  quality_.clear();
  queue_.clear();
  queued_score_.clear();
  if (blocks.empty()) return;
  int x0 = blocks[0]->key.x, x1 = x0, y0 = blocks[0]->key.y, y1 = y0;
  for (const Block* b : blocks) {
    x0 = std::min(x0, b->key.x); x1 = std::max(x1, b->key.x);
    y0 = std::min(y0, b->key.y); y1 = std::max(y1, b->key.y);
  }
  Rescore(x0, y0, x1, y1);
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

LevelStats LandingScorer::SiteStatsBruteForce(const BlockKey& k) const {
  LevelStats s;
  const int r = criteria_.site_radius_blocks;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const Block* b = map_.Find({k.x + dx, k.y + dy});
      if (b) s += map_.RecomputeStats(*b, b->chosen_level);
    }
  return s;
}

}  // namespace touchdown::map
