#include "daemon/mission/landing_truth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "daemon/options/world_config.h"
#include "modules/common/stats.h"
#include "sim/georaster.h"
#include "sim/safe_mask.h"

namespace touchdown {
namespace fs = std::filesystem;
namespace {

// A sequence's truth: its DEM and safe mask (truth/), the world's safe-mask
// criteria, and the DEM's posts around the map as a height grid for the
// truth discs.
class Truth {
 public:
  static StatusOr<Truth> Open(const SequenceReader& seq) {
    auto dem = sim::GeoRaster::Open(seq.TruthPath("dem.tif"));
    if (!dem.ok()) return dem.status();
    auto mask = sim::GeoRaster::Open(seq.TruthPath("safe_mask.tif"));
    if (!mask.ok()) return mask.status();
    TD_RETURN_IF_ERROR(dem->LoadAll());
    TD_RETURN_IF_ERROR(mask->LoadAll());
    Truth t(std::move(*dem), std::move(*mask));
    if (fs::exists(seq.dir() + "/world.yaml")) {
      auto job = LoadRenderJob(seq.dir() + "/world.yaml");
      if (job.ok()) t.criteria_ = job->safe_mask;
    }
    return t;
  }

  // The truth surface (bilinear between the DEM's posts) at a point.
  std::optional<double> Height(double x, double y) const {
    const Eigen::Vector2d px = dem_.info().PixelOfCrs(x, y);
    return dem_.SampleBilinear(px.x(), px.y());
  }

  // A cell holds the mean height of the surface over its square (its points
  // sample that square), so its truth is the truth surface's mean over the
  // square, not the height at its centre: on a canopy's rim the two differ
  // by metres. A bilinear patch's mean over a rectangle inside it is its
  // value at the rectangle's centre: the midpoint rule on squares half a
  // post spacing wide (aligned with the posts, as the map's cells are) is exact.
  std::optional<double> AreaMean(double x, double y, double side) const {
    const double post = std::abs(dem_.info().geotransform[1]);
    const int n = std::max(2, static_cast<int>(std::ceil(2 * side / post - 1e-9)));
    double sum = 0;
    for (int v = 0; v < n; ++v)
      for (int u = 0; u < n; ++u) {
        const auto h = Height(x + side * ((u + 0.5) / n - 0.5), y + side * ((v + 0.5) / n - 0.5));
        if (!h) return std::nullopt;
        sum += *h;
      }
    return sum / (n * n);
  }

  // Copies the DEM posts covering the map's block centres plus a disc into the grid Site() reads.
  void Cover(const map::ElevationMap& m) {
    const auto blocks = m.Blocks();
    if (blocks.empty()) return;
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const map::Block* b : blocks) {
      const Eigen::Vector2d c = m.BlockCentre(b->key);
      x0 = std::min(x0, c.x());
      x1 = std::max(x1, c.x());
      y0 = std::min(y0, c.y());
      y1 = std::max(y1, c.y());
    }
    const double* gt = dem_.info().geotransform;
    const double sp = std::abs(gt[1]), pad = criteria_.site_radius_m + 2 * sp + kMaxShiftM;
    const int c0 = std::max(0, static_cast<int>(std::floor((x0 - pad - gt[0]) / sp - 0.5)));
    const int c1 = std::min(dem_.info().width - 1, static_cast<int>(std::ceil((x1 + pad - gt[0]) / sp - 0.5)));
    const int r0 = std::max(0, static_cast<int>(std::floor((gt[3] - (y1 + pad)) / sp - 0.5)));
    const int r1 = std::min(dem_.info().height - 1, static_cast<int>(std::ceil((gt[3] - (y0 - pad)) / sp - 0.5)));
    if (c1 <= c0 || r1 <= r0) return;
    grid_ = sim::HeightGrid(c1 - c0 + 1, r1 - r0 + 1, gt[0] + (c0 + 0.5) * sp, gt[3] - (r1 + 0.5) * sp, sp);
    for (int j = 0; j < grid_.ny; ++j)
      for (int i = 0; i < grid_.nx; ++i) grid_.at(i, j) = dem_.Pixel(c0 + i, r1 - j);
  }

  // A site's truth is the truth mask's test (sim/safe_mask.h, the
  // sequence's criteria) on the truth DEM at the landing point itself, the
  // block centre. The mask's pixels are centred on whole metres and block
  // centres fall between them; on micro-relief a 5 m disc's slope moves by
  // up to 0.6 deg within those 0.7 m, so reading the nearest pixel would
  // judge another disc. nullopt where the grid does not hold the disc (unsafe).
  std::optional<sim::SiteStats> Site(const Eigen::Vector2d& map_xy) const {
    const Eigen::Vector2d xy = map_xy + shift_;
    const double r = criteria_.site_radius_m;
    if (grid_.nx == 0 || xy.x() - r < grid_.x0 || xy.x() + r > grid_.x_max() || xy.y() - r < grid_.y0 || xy.y() + r > grid_.y_max()) {
      return std::nullopt;
    }
    return sim::EvaluateSite(grid_, xy.x(), xy.y(), r);
  }
  bool Safe(const std::optional<sim::SiteStats>& t) const {
    return t && t->slope_deg <= criteria_.max_slope_deg && t->rms_m <= criteria_.max_rms_m &&
           t->max_residual_m <= criteria_.max_obstacle_m;
  }
  // Any of the (up to four) mask pixels nearest the point unsafe (false_safe_mask_any).
  bool MaskAnyUnsafe(const Eigen::Vector2d& map_xy) const {
    const Eigen::Vector2d xy = map_xy + shift_;
    const Eigen::Vector2d px = mask_.info().PixelOfCrs(xy.x(), xy.y());
    for (double c : {std::floor(px.x() + 1e-9), std::ceil(px.x() - 1e-9)})
      for (double r : {std::floor(px.y() + 1e-9), std::ceil(px.y() - 1e-9)}) {
        const int ci = static_cast<int>(c), ri = static_cast<int>(r);
        if (!mask_.IsLoaded(ci, ri) || mask_.Pixel(ci, ri) < 0.5) return true;
      }
    return false;
  }

  // Site() and MaskAnyUnsafe() judge the truth at a map point plus this
  // (the map's registration against the truth, EstimateRegistration).
  void SetShift(const Eigen::Vector2d& shift) { shift_ = shift; }
  static constexpr double kMaxShiftM = 6;  // the registration's search range, per axis

 private:
  Truth(sim::GeoRaster dem, sim::GeoRaster mask) : dem_(std::move(dem)), mask_(std::move(mask)) {}
  Eigen::Vector2d shift_ = Eigen::Vector2d::Zero();
  sim::GeoRaster dem_, mask_;
  sim::SafeMaskOptions criteria_;
  sim::HeightGrid grid_;
};

// false_safe, false_safe_mask_any, false_safe_sites: candidates whose truth
// disc is unsafe, each with the map's terms beside the truth's (and whether
// it was resolved). *resolved_false_safe: those of them the map resolved.
int WriteFalseSafe(const map::ElevationMap& m, const map::LandingScorer& scorer, const Truth& truth, Json* j,
                   int* resolved_false_safe, int* resolved_candidates) {
  struct FalseSafe {
    Eigen::Vector2d xy;
    map::SiteQuality q;
    std::optional<sim::SiteStats> truth;
  };
  std::vector<FalseSafe> sites;
  int mask_any = 0;
  for (const auto& c : scorer.Candidates()) {
    const Eigen::Vector2d xy = m.BlockCentre(c.key);
    mask_any += truth.MaskAnyUnsafe(xy);
    const std::optional<sim::SiteStats> t = truth.Site(xy);
    const map::SiteQuality& q = *scorer.Quality(c.key);
    *resolved_candidates += q.resolved;
    if (!truth.Safe(t)) {
      sites.push_back({xy, q, t});
      *resolved_false_safe += q.resolved;
    }
  }
  j->Key("false_safe").Value(static_cast<int>(sites.size()));
  j->Key("false_safe_mask_any").Value(mask_any);
  j->Key("false_safe_sites").BeginArray();
  for (const FalseSafe& f : sites) {
    j->BeginObject().Key("east_m").Value(f.xy.x()).Key("north_m").Value(f.xy.y());
    j->Key("slope_deg").Value(f.q.slope_deg).Key("slope_sigma_deg").Value(f.q.slope_sigma_deg);
    j->Key("plane_rms_m").Value(f.q.rms_m).Key("obstacle_m").Value(f.q.obstacle_m);
    j->Key("resolved").Value(f.q.resolved).Key("obstacle_resolved_m").Value(f.q.obstacle_resolved_m);
    j->Key("obstacle_kernel_m").Value(f.q.obstacle_kernel_m);
    if (f.truth) {
      j->Key("truth_slope_deg").Value(f.truth->slope_deg).Key("truth_plane_rms_m").Value(f.truth->rms_m);
      j->Key("truth_obstacle_m").Value(f.truth->max_residual_m);
    }
    j->EndObject();
  }
  j->EndArray();
  return static_cast<int>(sites.size());
}

// key: {sites, mean, sd, p5, p95} of e.
void WriteErrorSummary(const char* key, std::vector<double> e, Json* j) {
  std::sort(e.begin(), e.end());
  double sum = 0, sum2 = 0;
  for (double x : e) {
    sum += x;
    sum2 += x * x;
  }
  const double n = static_cast<double>(e.size()), mean = n > 0 ? sum / n : NAN;
  j->Key(key).BeginObject().Key("sites").Value(n).Key("mean").Value(mean).Key("min").Value(n > 0 ? e.front() : NAN);
  j->Key("sd").Value(n > 1 ? std::sqrt(std::max(0.0, sum2 / n - mean * mean)) : NAN);
  j->Key("p5").Value(n > 0 ? e[static_cast<size_t>(0.05 * (n - 1))] : NAN);
  j->Key("p95").Value(n > 0 ? e[static_cast<size_t>(0.95 * (n - 1))] : NAN).EndObject();
}

// truth_safe_sites, recall, missed_by: the truth-safe sites the map has seen
// whole (every block of the site present, the unknown fraction within the
// limit) and how many became candidates; site_*_err: the site terms against
// the truth's over every complete site (map minus truth), how far the map's
// judgement can be trusted near a threshold.
void WriteRecallAndSiteErrors(const map::ElevationMap& m, const map::LandingScorer& scorer, const map::LandingCriteria& lc,
                              const Truth& truth, Json* j, LandingTruthSummary* summary) {
  std::vector<double> slope_err, slope_err_sigmas, obstacle_err, obstacle_err_sigmas;
  int safe_sites = 0, safe_found = 0, safe_resolved = 0;
  int miss_slope = 0, miss_rms = 0, miss_obstacle = 0, miss_unknown = 0, miss_edge = 0;
  for (const map::Block* b : m.Blocks()) {
    const map::SiteQuality* q = scorer.Quality(b->key);
    if (!q || !q->complete || q->unknown_fraction > lc.max_unknown_fraction) continue;
    const Eigen::Vector2d xy = m.BlockCentre(b->key);
    const std::optional<sim::SiteStats> t = truth.Site(xy);
    if (t && summary) {
      summary->sites.push_back({xy.x(), xy.y(), q->candidate, truth.Safe(t), *q, t->slope_deg, t->rms_m, t->max_residual_m});
    }
    if (t) {
      slope_err.push_back(q->slope_deg - t->slope_deg);
      if (q->slope_sigma_deg > 0) slope_err_sigmas.push_back((q->slope_deg - t->slope_deg) / q->slope_sigma_deg);
      obstacle_err.push_back(q->obstacle_m - t->max_residual_m);
      // At candidates: how far below the truth the obstacle height read, in its sigmas (issue 22: never under -2).
      if (q->candidate && q->obstacle_sigma_m > 0) obstacle_err_sigmas.push_back((q->obstacle_m - t->max_residual_m) / q->obstacle_sigma_m);
    }
    if (!truth.Safe(t)) continue;
    ++safe_sites;
    safe_found += q->candidate;
    safe_resolved += q->resolved;
    if (!q->candidate) {  // why a truth-safe site was missed (a site can fail several)
      miss_slope += q->slope_deg + lc.slope_margin_sigmas * q->slope_sigma_deg > lc.max_slope_deg;
      miss_rms += q->rms_m > lc.max_rms_m;
      miss_obstacle += q->obstacle_bound_m > lc.max_obstacle_m;
      miss_unknown += q->unknown_fraction > lc.max_unknown_fraction;
      miss_edge += q->edge_cells > 0;
    }
  }
  if (summary) {
    summary->truth_safe_sites = safe_sites;
    summary->truth_safe_found = safe_found;
    summary->truth_safe_resolved = safe_resolved;
  }
  j->Key("truth_safe_sites").Value(safe_sites);
  j->Key("recall").Value(safe_sites ? static_cast<double>(safe_found) / safe_sites : NAN);
  j->Key("resolved_recall").Value(safe_sites ? static_cast<double>(safe_resolved) / safe_sites : NAN);
  j->Key("missed_by").BeginObject().Key("slope").Value(miss_slope).Key("rms").Value(miss_rms);
  j->Key("obstacle").Value(miss_obstacle).Key("unknown").Value(miss_unknown).Key("edge").Value(miss_edge).EndObject();
  WriteErrorSummary("site_slope_err_deg", std::move(slope_err), j);            // map's site slope minus the truth disc's
  WriteErrorSummary("site_slope_err_sigmas", std::move(slope_err_sigmas), j);  // the same over the map's slope sigma
  WriteErrorSummary("site_obstacle_err_m", std::move(obstacle_err), j);        // map's obstacle height minus the truth disc's
  WriteErrorSummary("candidate_obstacle_err_sigmas", std::move(obstacle_err_sigmas), j);  // the same over its sigma, at candidates
}

// "cell_err_sigmas": how well the finest level's cell sigma (map::CellSigma)
// describes its error against the truth's mean over the cell, the figure
// obstacle heights are read from: pooled (cells, within 1 / 2 sigma, rms of
// error / sigma, rms error) and by the references fused into the cell.
// With `shift` and `offset` (a registration): against the truth at the
// cell's point plus the shift, the offset removed.
void WriteCellCalibration(const SequenceReader& seq, const map::ElevationMap& m, const map::MapOptions& mo, const Truth& truth,
                          Json* j, const Eigen::Vector2d& shift = Eigen::Vector2d::Zero(), double offset = 0) {
  struct Bin {
    double n = 0, in1 = 0, in2 = 0, z2 = 0, e2 = 0;
    void Add(double e, double sg) {
      const double z = e / sg;
      n += 1;
      in1 += std::abs(z) <= 1;
      in2 += std::abs(z) <= 2;
      z2 += z * z;
      e2 += e * e;
    }
    void Write(Json* j) const {
      j->Key("cells").Value(n).Key("within_1sigma").Value(n > 0 ? in1 / n : NAN).Key("within_2sigma").Value(n > 0 ? in2 / n : NAN);
      j->Key("rms_err_sigmas").Value(n > 0 ? std::sqrt(z2 / n) : NAN).Key("rms_err_m").Value(n > 0 ? std::sqrt(e2 / n) : NAN);
    }
  };
  constexpr int kBatchBins = 6;  // 1, 2, 3, 4, 5, 6 or more references
  Bin all;
  std::array<Bin, kBatchBins> by_batches;
  const float w_min = m.min_known_weight();
  const double cs = mo.cell_size_m[0];
  for (const map::Block* b : m.Blocks()) {
    const map::Level& L = b->levels[0];
    const Eigen::Vector2d org = m.BlockOrigin(b->key);
    for (int i = 0; i < L.n * L.n; ++i) {
      const map::MapCell& c = L.cells[i];
      if (c.w < w_min || c.batches == 0) continue;
      const auto h = truth.AreaMean(org.x() + (i % L.n + 0.5) * cs + shift.x(), org.y() + (i / L.n + 0.5) * cs + shift.y(), cs);
      if (!h) continue;
      const double e = c.z + seq.origin().height_m - offset - *h, sg = map::CellSigma(c);
      all.Add(e, sg);
      by_batches[std::min<int>(c.batches, kBatchBins) - 1].Add(e, sg);
    }
  }
  j->Key("cell_err_sigmas").BeginObject();
  all.Write(j);
  j->Key("by_references").BeginArray();
  for (int k = 0; k < kBatchBins; ++k) {
    j->BeginObject().Key("references").Value(k + 1);
    by_batches[k].Write(j);
    j->EndObject();
  }
  j->EndArray().EndObject();
}

// Calls f(x, y, cell_size, cell) for every known cell of each block's chosen level.
template <typename F>
void ForEachChosenCell(const map::ElevationMap& m, const map::MapOptions& mo, F&& f) {
  const float w_min = m.min_known_weight();
  for (const map::Block* b : m.Blocks()) {
    const map::Level& L = b->levels[b->chosen_level];
    const double cs = mo.cell_size_m[b->chosen_level];
    const Eigen::Vector2d org = m.BlockOrigin(b->key);
    for (int i = 0; i < L.n * L.n; ++i) {
      if (L.cells[i].w < w_min) continue;
      f(org.x() + (i % L.n + 0.5) * cs, org.y() + (i / L.n + 0.5) * cs, cs, L.cells[i]);
    }
  }
}

// elev_rmse_m (against the truth's mean over each cell), elev_rmse_centre_m
// (against the height at its centre), elev_offset_m (the mean error) and
// elev_rmse_offset_m (the RMSE with it removed), elev_median_abs_m, known_cells_compared:
// every known cell of each block's chosen level.
void WriteElevationErrors(const SequenceReader& seq, const map::ElevationMap& m, const map::MapOptions& mo, const Truth& truth,
                          Json* j, LandingTruthSummary* summary) {
  std::vector<double> abs_err;
  double sq = 0, sq_centre = 0, sum = 0;
  ForEachChosenCell(m, mo, [&](double x, double y, double cs, const map::MapCell& c) {
    const auto h = truth.AreaMean(x, y, cs), hc = truth.Height(x, y);
    if (!h || !hc) return;
    const double z = c.z + seq.origin().height_m;
    abs_err.push_back(std::abs(z - *h));
    sum += z - *h;
    sq += (z - *h) * (z - *h);
    sq_centre += (z - *hc) * (z - *hc);
  });
  std::sort(abs_err.begin(), abs_err.end());
  const double n = static_cast<double>(abs_err.size());
  j->Key("elev_rmse_m").Value(n > 0 ? std::sqrt(sq / n) : NAN);
  j->Key("elev_rmse_centre_m").Value(n > 0 ? std::sqrt(sq_centre / n) : NAN);
  // With one global height offset (the mean error) removed: the map's shape error.
  const double offset = n > 0 ? sum / n : NAN;
  j->Key("elev_offset_m").Value(offset);
  const double rmse_offset = n > 0 ? std::sqrt(std::max(0.0, sq / n - offset * offset)) : NAN;
  j->Key("elev_rmse_offset_m").Value(rmse_offset);
  if (summary) {
    summary->elev_rmse_m = n > 0 ? std::sqrt(sq / n) : NAN;
    summary->elev_rmse_offset_m = rmse_offset;
  }
  j->Key("elev_median_abs_m").Value(n > 0 ? abs_err[abs_err.size() / 2] : NAN);
  j->Key("known_cells_compared").Value(n);
  WriteCellCalibration(seq, m, mo, truth, j);
}

// "export": the exported raster (issue 28) against the truth. level and
// cell_m of its grid; elevation_known_fraction: of the pixels with a landing
// score (the blocks the map has seen), the share with an elevation, and
// the same over the interior blocks (elevation_known_fraction_interior) and
// over the ground the known pixels enclose (elevation_known_fraction_enclosed:
// map::RasterCoverage::enclosed, the speckle measure);
// from_level: the share of those from each map level; elev_rmse_m over
// the exported source cells, each once, against the truth's mean over the cell;
// sigma_median_m: per level, the median sigma of the pixels from it.
void WriteExportErrors(const map::MapRaster& r, const map::MapOptions& mo, double origin_height_m, const Truth& truth, Json* j,
                       LandingTruthSummary* summary) {
  const map::RasterCoverage cov = map::Coverage(r);
  double sq = 0;
  size_t cells = 0;
  std::array<std::vector<double>, map::kLevels> sigmas;
  for (int row = 0; row < r.height; ++row)
    for (int col = 0; col < r.width; ++col) {
      const size_t k = static_cast<size_t>(row) * r.width + col;
      if (!std::isfinite(r.score[k]) || !std::isfinite(r.elevation[k])) continue;
      const int l = static_cast<int>(r.source_level[k]);
      if (l >= 0 && l < map::kLevels && std::isfinite(r.variance[k])) sigmas[l].push_back(std::sqrt(std::max(0.0f, r.variance[k])));
      const int ratio = static_cast<int>(std::lround(mo.cell_size_m[l] / r.cell_m));
      if (col % ratio || row % ratio) continue;  // the source cell's top-left pixel stands for it
      const double x = r.x0 + (col + 0.5 * ratio) * r.cell_m, y = r.y_top - (row + 0.5 * ratio) * r.cell_m;
      const auto h = truth.AreaMean(x, y, mo.cell_size_m[l]);
      if (!h) continue;
      const double e = r.elevation[k] + origin_height_m - *h;
      sq += e * e;
      ++cells;
    }
  // The same over the interior: blocks whose eight neighbours the map holds too (the
  // footprint's edge blocks are seen in part, and what they did not see is rightly unknown).
  const int n = static_cast<int>(std::lround(r.block_m / r.cell_m));
  auto scored_block = [&](int bx, int by) {
    if (bx < 0 || by < 0 || (bx + 1) * n > r.width || (by + 1) * n > r.height) return false;
    return std::isfinite(r.score[static_cast<size_t>(by * n) * r.width + bx * n]);
  };
  size_t interior = 0, interior_known = 0;
  for (int by = 0; by * n < r.height; ++by)
    for (int bx = 0; bx * n < r.width; ++bx) {
      bool inside = true;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) inside = inside && scored_block(bx + dx, by + dy);
      if (!inside) continue;
      for (int v = by * n; v < (by + 1) * n; ++v)
        for (int u = bx * n; u < (bx + 1) * n; ++u) {
          ++interior;
          interior_known += std::isfinite(r.elevation[static_cast<size_t>(v) * r.width + u]);
        }
    }
  j->Key("export").BeginObject().Key("level").Value(r.level).Key("cell_m").Value(r.cell_m);
  j->Key("elevation_known_fraction").Value(cov.scored ? cov.known_fraction() : NAN);
  j->Key("elevation_known_fraction_interior").Value(interior ? static_cast<double>(interior_known) / interior : NAN);
  j->Key("elevation_known_fraction_enclosed").Value(cov.enclosed ? cov.enclosed_known_fraction() : NAN);
  j->Key("from_level").BeginArray();
  for (size_t n : cov.from_level) j->Value(cov.known ? static_cast<double>(n) / cov.known : NAN);
  j->EndArray();
  j->Key("sigma_median_m").BeginArray();
  for (int l = 0; l < map::kLevels; ++l) {
    const double med = Median(sigmas[l], static_cast<double>(NAN));
    j->Value(med);
    if (summary) {
      summary->level_share[l] = cov.known ? static_cast<double>(cov.from_level[l]) / cov.known : NAN;
      summary->level_sigma_median_m[l] = med;
    }
  }
  j->EndArray();
  j->Key("elev_rmse_m").Value(cells ? std::sqrt(sq / cells) : NAN).Key("cells_compared").Value(static_cast<double>(cells));
  j->EndObject();
}

// The map's registration against the truth: the horizontal shift s and the
// height offset c that best carry the map onto the truth surface,
// z_map(x) ~ truth(x + s) + c, over the known cells of each block's chosen
// level (at most ~30000 of them, evenly taken): a 1 m grid search on the
// robust RMSE (residuals clipped at 2 m about their median), then robust
// least squares. The own
// stamps' absolute position is the GPS/INS's, and a receiver's bias wanders
// by metres (issue 27): the map then holds the right surface a few metres
// off, and on slopes that reads as height error and, at a slope break, as a
// wrong site slope. Registered, the figures say how good the map's shape is
// (the vehicle flies to a site on the same GPS, so what it meets is the
// shift's change between mapping and landing, not the shift).
struct Registration {
  Eigen::Vector2d shift = Eigen::Vector2d::Zero();
  double offset_m = NAN, rmse_m = NAN, rmse_unshifted_m = NAN;
  double shift_sigma_m = NAN;  // the larger axis's, from the fit's covariance
  size_t cells = 0;
};

Registration EstimateRegistration(const SequenceReader& seq, const map::ElevationMap& m, const map::MapOptions& mo, const Truth& truth) {
  struct Sample {
    double x, y, z;
  };
  std::vector<Sample> all;
  ForEachChosenCell(m, mo, [&](double x, double y, double, const map::MapCell& c) { all.push_back({x, y, c.z + seq.origin().height_m}); });
  Registration r;
  if (all.empty()) return r;
  const size_t stride = std::max<size_t>(1, all.size() / 30000);
  std::vector<Sample> samples;
  for (size_t i = 0; i < all.size(); i += stride) samples.push_back(all[i]);
  std::vector<double> e;
  // Robust RMSE at shift s, and the median residual (the offset).
  auto cost = [&](const Eigen::Vector2d& sh, double* offset) {
    e.clear();
    for (const Sample& p : samples) {
      const auto h = truth.Height(p.x + sh.x(), p.y + sh.y());
      if (h) e.push_back(p.z - *h);
    }
    if (e.size() < samples.size() / 2 || e.empty()) return std::numeric_limits<double>::infinity();
    const double med = Median(e);
    double sq = 0;
    for (double v : e) sq += std::min(4.0, (v - med) * (v - med));
    if (offset) *offset = med;
    return std::sqrt(sq / static_cast<double>(e.size()));
  };
  // The basin on a 1 m grid, then Gauss-Newton on (s, c) with Huber weights
  // (DEM co-registration as Nuth and Kaab 2011 do it, on the residuals'
  // slope dependence): r = z - h(x + s) - c, d r / d(s, c) = -(h_x, h_y, 1).
  Eigen::Vector2d best = Eigen::Vector2d::Zero();
  double best_cost = cost(best, nullptr);
  r.rmse_unshifted_m = best_cost;
  for (double dy = -Truth::kMaxShiftM; dy <= Truth::kMaxShiftM + 1e-9; dy += 1.0)
    for (double dx = -Truth::kMaxShiftM; dx <= Truth::kMaxShiftM + 1e-9; dx += 1.0) {
      const double c = cost(Eigen::Vector2d(dx, dy), nullptr);
      if (c < best_cost) {
        best_cost = c;
        best = Eigen::Vector2d(dx, dy);
      }
    }
  double offset = 0;
  cost(best, &offset);
  constexpr double kStep = 0.25;  // [m] the truth surface's gradient by central differences
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  double sigma = 1;
  for (int iter = 0; iter < 12; ++iter) {
    H.setZero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    std::vector<double> abs_r;
    abs_r.reserve(samples.size());
    for (const Sample& p : samples) {
      const double x = p.x + best.x(), y = p.y + best.y();
      const auto h = truth.Height(x, y), hxp = truth.Height(x + kStep, y), hxm = truth.Height(x - kStep, y);
      const auto hyp = truth.Height(x, y + kStep), hym = truth.Height(x, y - kStep);
      if (!h || !hxp || !hxm || !hyp || !hym) continue;
      const double res = p.z - *h - offset;
      abs_r.push_back(std::abs(res));
      const double u = std::abs(res) / (2 * sigma), w = u <= 1 ? 1.0 : 1.0 / u;
      const Eigen::Vector3d J(-(*hxp - *hxm) / (2 * kStep), -(*hyp - *hym) / (2 * kStep), -1);
      H += w * J * J.transpose();
      g += w * J * res;
    }
    if (abs_r.size() < 10) break;
    sigma = std::max(1e-3, 1.4826 * Median(abs_r));
    const Eigen::Vector3d step = -(H + 1e-9 * Eigen::Matrix3d::Identity()).ldlt().solve(g);
    if (!step.allFinite()) break;
    best += step.head<2>();
    offset += step(2);
    if (best.cwiseAbs().maxCoeff() > Truth::kMaxShiftM) {  // off the searched range: not a registration
      best = best.cwiseMax(-Truth::kMaxShiftM).cwiseMin(Truth::kMaxShiftM);
      break;
    }
    if (step.head<2>().norm() < 1e-3) break;
  }
  const Eigen::Matrix3d cov = sigma * sigma * H.inverse();
  r.shift_sigma_m = cov.allFinite() ? std::sqrt(std::max(0.0, std::max(cov(0, 0), cov(1, 1)))) : NAN;
  r.shift = best;
  r.rmse_m = cost(best, &r.offset_m);
  r.cells = samples.size();
  return r;
}

}  // namespace

Status WriteSiteComparisonsCsv(const std::string& path, const std::vector<SiteComparison>& sites) {
  std::ofstream f(path);
  if (!f) return Status::Error("cannot write " + path);
  f << "east_m,north_m,candidate,truth_safe,slope_deg,slope_sigma_deg,rms_m,obstacle_m,unknown_fraction,edge_cells,"
       "truth_slope_deg,truth_rms_m,truth_obstacle_m,obstacle_sigma_m,obstacle_bound_m,resolved,obstacle_resolved_m,"
       "obstacle_kernel_m\n";
  f.precision(9);
  for (const SiteComparison& c : sites) {
    f << c.east_m << "," << c.north_m << "," << c.candidate << "," << c.truth_safe << "," << c.map.slope_deg << ","
      << c.map.slope_sigma_deg << "," << c.map.rms_m << "," << c.map.obstacle_m << "," << c.map.unknown_fraction << ","
      << c.map.edge_cells << "," << c.truth_slope_deg << "," << c.truth_rms_m << "," << c.truth_obstacle_m << ","
      << c.map.obstacle_sigma_m << "," << c.map.obstacle_bound_m << "," << c.map.resolved << "," << c.map.obstacle_resolved_m
      << "," << c.map.obstacle_kernel_m << "\n";
  }
  f.close();
  return f ? Status::Ok() : Status::Error("error writing " + path);
}

Status WriteLandingTruthMetrics(const SequenceReader& seq, const map::ElevationMap& m, const map::LandingScorer& scorer,
                                const map::MapOptions& mo, const map::LandingCriteria& lc, Json* j,
                                LandingTruthSummary* summary, const map::MapRaster* exported) {
  auto truth = Truth::Open(seq);
  if (!truth.ok()) return truth.status();
  truth->Cover(m);
  if (summary) *summary = {};
  int resolved_false_safe = 0, resolved_candidates = 0;
  const int false_safe = WriteFalseSafe(m, scorer, *truth, j, &resolved_false_safe, &resolved_candidates);
  j->Key("resolved_candidates").Value(resolved_candidates).Key("resolved_false_safe").Value(resolved_false_safe);
  if (summary) {
    summary->candidates = static_cast<int>(scorer.candidate_count());
    summary->false_safe = false_safe;
    summary->resolved_candidates = resolved_candidates;
    summary->resolved_false_safe = resolved_false_safe;
  }
  WriteRecallAndSiteErrors(m, scorer, lc, *truth, j, summary);
  WriteElevationErrors(seq, m, mo, *truth, j, summary);
  if (exported) WriteExportErrors(*exported, mo, seq.origin().height_m, *truth, j, summary);
  // The same judged on the registered map (see Registration).
  const Registration reg = EstimateRegistration(seq, m, mo, *truth);
  j->Key("registered").BeginObject();
  j->Key("shift_east_m").Value(reg.shift.x()).Key("shift_north_m").Value(reg.shift.y()).Key("offset_m").Value(reg.offset_m);
  j->Key("elev_rmse_m").Value(reg.rmse_m).Key("elev_rmse_unshifted_m").Value(reg.rmse_unshifted_m);
  j->Key("shift_sigma_m").Value(reg.shift_sigma_m).Key("cells").Value(static_cast<double>(reg.cells));
  truth->SetShift(reg.shift);
  int reg_resolved_fs = 0, reg_resolved = 0;
  const int reg_false_safe = WriteFalseSafe(m, scorer, *truth, j, &reg_resolved_fs, &reg_resolved);
  j->Key("resolved_false_safe").Value(reg_resolved_fs);
  LandingTruthSummary reg_summary;
  WriteRecallAndSiteErrors(m, scorer, lc, *truth, j, &reg_summary);
  if (std::isfinite(reg.offset_m)) WriteCellCalibration(seq, m, mo, *truth, j, reg.shift, reg.offset_m);
  j->EndObject();
  if (summary) {
    summary->registration_shift_m = reg.shift;
    summary->registered_false_safe = reg_false_safe;
    summary->registered_truth_safe_sites = reg_summary.truth_safe_sites;
    summary->registered_truth_safe_found = reg_summary.truth_safe_found;
    summary->registered_elev_rmse_m = reg.rmse_m;
  }
  return Status::Ok();
}

}  // namespace touchdown
