#include "daemon/mission/landing_truth.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "daemon/options/world_config.h"
#include "sim/georaster.h"
#include "sim/safe_mask.h"

namespace touchdown {
namespace fs = std::filesystem;

Status WriteLandingTruthMetrics(const SequenceReader& seq, const map::ElevationMap& m, const map::LandingScorer& scorer,
                                const map::MapOptions& mo, const map::LandingCriteria& lc, Json* j) {
  auto dem = sim::GeoRaster::Open(seq.TruthPath("dem.tif"));
  auto mask = sim::GeoRaster::Open(seq.TruthPath("safe_mask.tif"));
  if (!dem.ok()) return dem.status();
  if (!mask.ok()) return mask.status();
  TD_RETURN_IF_ERROR(dem->LoadAll());
  TD_RETURN_IF_ERROR(mask->LoadAll());
  auto sample = [](const sim::GeoRaster& r, double x, double y, bool nearest) -> std::optional<double> {
    const Eigen::Vector2d px = r.info().PixelOfCrs(x, y);
    const double col = px.x(), row = px.y();
    if (nearest) {
      const int c = static_cast<int>(std::lround(col)), rr = static_cast<int>(std::lround(row));
      if (!r.IsLoaded(c, rr)) return std::nullopt;
      return r.Pixel(c, rr);
    }
    return r.SampleBilinear(col, row);
  };
  // A cell holds the mean height of the surface over its square (its points
  // sample that square), so its truth is the truth surface's mean over the
  // square, not the height at its centre: on a canopy's rim the two differ
  // by metres. The truth surface is bilinear between the DEM's posts, and a
  // bilinear patch's mean over a rectangle inside it is its value at the
  // rectangle's centre: the midpoint rule on squares half a post spacing
  // wide (aligned with the posts, as the map's cells are) is exact.
  const double post = std::abs(dem->info().geotransform[1]);
  auto area_mean = [&](double x, double y, double side) -> std::optional<double> {
    const int n = std::max(2, static_cast<int>(std::ceil(2 * side / post - 1e-9)));
    double sum = 0;
    for (int v = 0; v < n; ++v)
      for (int u = 0; u < n; ++u) {
        const auto h = sample(*dem, x + side * ((u + 0.5) / n - 0.5), y + side * ((v + 0.5) / n - 0.5), false);
        if (!h) return std::nullopt;
        sum += *h;
      }
    return sum / (n * n);
  };
  std::vector<double> abs_err;
  double sq = 0, sq_centre = 0;
  for (const map::Block* b : m.Blocks()) {
    const map::Level& L = b->levels[b->chosen_level];
    const double cs = mo.cell_size_m[b->chosen_level];
    const Eigen::Vector2d org = m.BlockOrigin(b->key);
    const float w_min = m.min_known_weight();
    for (int i = 0; i < L.n * L.n; ++i) {
      if (L.cells[i].w < w_min) continue;
      const double x = org.x() + (i % L.n + 0.5) * cs, y = org.y() + (i / L.n + 0.5) * cs;
      const auto h = area_mean(x, y, cs), hc = sample(*dem, x, y, false);
      if (!h || !hc) continue;
      const double e = L.cells[i].z + seq.origin().height_m - *h, ec = L.cells[i].z + seq.origin().height_m - *hc;
      abs_err.push_back(std::abs(e));
      sq += e * e;
      sq_centre += ec * ec;
    }
  }
  // A site's truth is the truth mask's test (sim/safe_mask.h, the
  // sequence's safe_mask criteria) on the truth DEM at the landing point
  // itself, the block centre. The mask's pixels are centred on whole metres
  // and block centres fall between them; on micro-relief a 5 m disc's slope
  // moves by up to 0.6 deg within those 0.7 m, so reading the nearest pixel
  // would judge another disc. `false_safe_mask_any` also counts candidates
  // with any of the (up to four) mask pixels nearest the centre unsafe.
  sim::SafeMaskOptions smo;
  if (fs::exists(seq.dir() + "/world.yaml")) {
    auto job = LoadRenderJob(seq.dir() + "/world.yaml");
    if (job.ok()) smo = job->safe_mask;
  }
  sim::HeightGrid truth_grid;
  {
    const auto blocks = m.Blocks();
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const map::Block* b : blocks) {
      const Eigen::Vector2d c = m.BlockCentre(b->key);
      x0 = std::min(x0, c.x()); x1 = std::max(x1, c.x());
      y0 = std::min(y0, c.y()); y1 = std::max(y1, c.y());
    }
    const double* gt = dem->info().geotransform;
    const double sp = std::abs(gt[1]), pad = smo.site_radius_m + 2 * sp;
    if (!blocks.empty()) {
      // DEM posts (pixel centres) covering the blocks' centres plus the disc.
      const int c0 = std::max(0, static_cast<int>(std::floor((x0 - pad - gt[0]) / sp - 0.5)));
      const int c1 = std::min(dem->info().width - 1, static_cast<int>(std::ceil((x1 + pad - gt[0]) / sp - 0.5)));
      const int r0 = std::max(0, static_cast<int>(std::floor((gt[3] - (y1 + pad)) / sp - 0.5)));
      const int r1 = std::min(dem->info().height - 1, static_cast<int>(std::ceil((gt[3] - (y0 - pad)) / sp - 0.5)));
      if (c1 > c0 && r1 > r0) {
        truth_grid = sim::HeightGrid(c1 - c0 + 1, r1 - r0 + 1, gt[0] + (c0 + 0.5) * sp, gt[3] - (r1 + 0.5) * sp, sp);
        for (int j = 0; j < truth_grid.ny; ++j)
          for (int i = 0; i < truth_grid.nx; ++i) truth_grid.at(i, j) = dem->Pixel(c0 + i, r1 - j);
      }
    }
  }
  // The truth disc at a landing point (nullopt where the truth DEM does not hold it; such a site is unsafe).
  auto truth_site = [&](const Eigen::Vector2d& xy) -> std::optional<sim::SiteStats> {
    if (truth_grid.nx == 0 || xy.x() - smo.site_radius_m < truth_grid.x0 || xy.x() + smo.site_radius_m > truth_grid.x_max() ||
        xy.y() - smo.site_radius_m < truth_grid.y0 || xy.y() + smo.site_radius_m > truth_grid.y_max()) {
      return std::nullopt;
    }
    return sim::EvaluateSite(truth_grid, xy.x(), xy.y(), smo.site_radius_m);
  };
  auto safe = [&](const std::optional<sim::SiteStats>& t) {
    return t && t->slope_deg <= smo.max_slope_deg && t->rms_m <= smo.max_rms_m && t->max_residual_m <= smo.max_obstacle_m;
  };
  auto mask_any_unsafe = [&](const Eigen::Vector2d& xy) {
    const Eigen::Vector2d px = mask->info().PixelOfCrs(xy.x(), xy.y());
    const double col = px.x(), row = px.y();
    for (double c : {std::floor(col + 1e-9), std::ceil(col - 1e-9)})
      for (double r : {std::floor(row + 1e-9), std::ceil(row - 1e-9)}) {
        const int ci = static_cast<int>(c), ri = static_cast<int>(r);
        if (!mask->IsLoaded(ci, ri) || mask->Pixel(ci, ri) < 0.5) return true;
      }
    return false;
  };
  int false_safe = 0, safe_sites = 0, safe_found = 0;
  int miss_slope = 0, miss_rms = 0, miss_obstacle = 0, miss_unknown = 0, miss_edge = 0;
  int false_safe_mask_any = 0;
  struct FalseSafe {  // a false-safe candidate: the map's terms beside the truth's
    Eigen::Vector2d xy;
    map::SiteQuality q;
    std::optional<sim::SiteStats> truth;
  };
  std::vector<FalseSafe> fs_sites;
  for (const auto& c : scorer.Candidates()) {
    const Eigen::Vector2d xy = m.BlockCentre(c.key);
    false_safe_mask_any += mask_any_unsafe(xy);
    const std::optional<sim::SiteStats> t = truth_site(xy);
    if (safe(t)) continue;
    ++false_safe;
    fs_sites.push_back({xy, *scorer.Quality(c.key), t});
  }
  // Recall: truth-safe sites the map has seen whole (every block of the
  // site present, the unknown fraction within the limit) that became
  // candidates.
  // Site terms against the truth's over every complete site (map minus
  // truth): how far the map's judgement can be trusted near a threshold.
  std::vector<double> slope_err, slope_err_sigmas, obstacle_err;
  for (const map::Block* b : m.Blocks()) {
    const map::SiteQuality* q = scorer.Quality(b->key);
    if (!q || !q->complete || q->unknown_fraction > lc.max_unknown_fraction) continue;
    const Eigen::Vector2d xy = m.BlockCentre(b->key);
    const std::optional<sim::SiteStats> t = truth_site(xy);
    if (t) {
      slope_err.push_back(q->slope_deg - t->slope_deg);
      if (q->slope_sigma_deg > 0) slope_err_sigmas.push_back((q->slope_deg - t->slope_deg) / q->slope_sigma_deg);
      obstacle_err.push_back(q->obstacle_m - t->max_residual_m);
    }
    if (!safe(t)) continue;
    ++safe_sites;
    safe_found += q->candidate;
    if (!q->candidate) {  // why a truth-safe site was missed (a site can fail several)
      miss_slope += q->slope_deg + lc.slope_margin_sigmas * q->slope_sigma_deg > lc.max_slope_deg;
      miss_rms += q->rms_m > lc.max_rms_m;
      miss_obstacle += q->obstacle_m > lc.max_obstacle_m;
      miss_unknown += q->unknown_fraction > lc.max_unknown_fraction;
      miss_edge += q->edge_cells > 0;
    }
  }
  std::sort(abs_err.begin(), abs_err.end());
  j->Key("false_safe").Value(false_safe);
  j->Key("false_safe_mask_any").Value(false_safe_mask_any);
  j->Key("false_safe_sites").BeginArray();
  for (const FalseSafe& f : fs_sites) {
    j->BeginObject().Key("east_m").Value(f.xy.x()).Key("north_m").Value(f.xy.y());
    j->Key("slope_deg").Value(f.q.slope_deg).Key("slope_sigma_deg").Value(f.q.slope_sigma_deg).Key("plane_rms_m").Value(f.q.rms_m).Key("obstacle_m").Value(f.q.obstacle_m);
    if (f.truth) {
      j->Key("truth_slope_deg").Value(f.truth->slope_deg).Key("truth_plane_rms_m").Value(f.truth->rms_m);
      j->Key("truth_obstacle_m").Value(f.truth->max_residual_m);
    }
    j->EndObject();
  }
  j->EndArray();
  j->Key("truth_safe_sites").Value(safe_sites);
  j->Key("recall").Value(safe_sites ? static_cast<double>(safe_found) / safe_sites : NAN);
  j->Key("missed_by").BeginObject().Key("slope").Value(miss_slope).Key("rms").Value(miss_rms);
  j->Key("obstacle").Value(miss_obstacle).Key("unknown").Value(miss_unknown).Key("edge").Value(miss_edge).EndObject();
  auto error_summary = [&](const char* key, std::vector<double> e) {
    std::sort(e.begin(), e.end());
    double sum = 0, sum2 = 0;
    for (double x : e) { sum += x; sum2 += x * x; }
    const double n = static_cast<double>(e.size()), mean = n > 0 ? sum / n : NAN;
    j->Key(key).BeginObject().Key("sites").Value(n).Key("mean").Value(mean);
    j->Key("sd").Value(n > 1 ? std::sqrt(std::max(0.0, sum2 / n - mean * mean)) : NAN);
    j->Key("p5").Value(n > 0 ? e[static_cast<size_t>(0.05 * (n - 1))] : NAN);
    j->Key("p95").Value(n > 0 ? e[static_cast<size_t>(0.95 * (n - 1))] : NAN).EndObject();
  };
  error_summary("site_slope_err_deg", slope_err);      // map's site slope minus the truth disc's
  error_summary("site_slope_err_sigmas", slope_err_sigmas);  // the same over the map's slope sigma
  error_summary("site_obstacle_err_m", obstacle_err);  // map's obstacle height minus the truth disc's
  j->Key("elev_rmse_m").Value(abs_err.empty() ? NAN : std::sqrt(sq / abs_err.size()));
  j->Key("elev_rmse_centre_m").Value(abs_err.empty() ? NAN : std::sqrt(sq_centre / abs_err.size()));
  j->Key("elev_median_abs_m").Value(abs_err.empty() ? NAN : abs_err[abs_err.size() / 2]);
  j->Key("known_cells_compared").Value(static_cast<double>(abs_err.size()));
  return Status::Ok();
}

}  // namespace touchdown
