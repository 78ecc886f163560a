#include "daemon/eval/eval_campaign.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <glog/logging.h>
#include <opencv2/imgcodecs.hpp>

#include "daemon/eval/eval_depth.h"
#include "daemon/eval/eval_landing.h"
#include "daemon/eval/eval_motion.h"
#include "daemon/eval/plot.h"
#include "daemon/mission/landing_truth.h"
#include "daemon/mission/report.h"
#include "daemon/options/world_config.h"
#include "modules/common/files.h"
#include "modules/common/stats.h"
#include "sim/georaster.h"
#include "sim/noise.h"

namespace touchdown {
namespace fs = std::filesystem;
namespace {

// The camera every world flies: VGA, 60 deg across. Its along-track footprint
// is 2 tan(vfov/2) = 0.866 x the altitude.
constexpr int kWidth = 640, kHeight = 480;
constexpr double kHfovDeg = 60;
constexpr double kFootprintPerAltitude = 2 * 0.75 * 0.57735026918962576;  // (480/640) tan(30 deg), both sides

class Draw {
 public:
  explicit Draw(uint64_t seed) : rng_(seed) {}
  double U(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }
  int I(int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng_); }
  bool P(double p) { return U(0, 1) < p; }
  uint64_t Seed() { return rng_() & 0xffffffffull; }

 private:
  std::mt19937_64 rng_;
};

constexpr double kNan = NAN;


}  // namespace

StatusOr<CampaignDem> ParseCampaignDem(const std::string& spec) {
  CampaignDem d;
  const size_t at = spec.rfind('@');
  d.path = spec.substr(0, at);
  if (d.path.empty()) return Status::Error("--dem needs PATH or PATH@LAT,LON, got '" + spec + "'");
  if (at != std::string::npos) {
    const std::string ll = spec.substr(at + 1);
    char extra;
    if (std::sscanf(ll.c_str(), "%lf,%lf%c", &d.lat_deg, &d.lon_deg, &extra) != 2 || !(std::abs(d.lat_deg) <= 85) ||
        !(std::abs(d.lon_deg) <= 180)) {
      return Status::Error("--dem " + spec + ": the centre must be LAT,LON in degrees (|lat| <= 85, |lon| <= 180)");
    }
    d.has_centre = true;
  }
  auto r = sim::GeoRaster::Open(d.path);
  if (!r.ok()) return r.status();
  if (!d.has_centre) {
    if (!r->info().geographic) {
      return Status::Error("--dem " + d.path + ": a projected DEM needs its worlds' centre: PATH@LAT,LON");
    }
    d.lat_deg = 0.5 * (r->info().first_post_lat_deg + r->info().last_post_lat_deg);
    d.lon_deg = 0.5 * (r->info().first_post_lon_deg + r->info().last_post_lon_deg);
    d.has_centre = true;
  }
  return d;
}

Status EvalCampaignOptions::Validate() const {
  if (worlds < 1 || worlds > 10000) return Status::Error("--worlds must be in [1, 10000]" + Got(worlds));
  if (first < 0) return Status::Error("--first must be >= 0" + Got(first));
  if (poses != "truth" && poses != "window") return Status::Error("--poses must be truth or window, got '" + poses + "'");
  if (frames < 24 || frames > 2000) return Status::Error("--frames must be in [24, 2000]" + Got(frames));
  if (max_redraws < 0 || max_redraws > 100) return Status::Error("--max-redraws must be in [0, 100]" + Got(max_redraws));
  if (out_dir.empty()) return Status::Error("--out must not be empty");
  return Status::Ok();
}

StatusOr<CampaignWorld> DrawCampaignWorld(uint64_t seed, int index, int attempt, int frames,
                                          const std::vector<CampaignDem>& dems) {
  Draw d(sim::Hash64(sim::Hash64(seed * 0x9e3779b97f4a7c15ull + static_cast<uint64_t>(index)) + static_cast<uint64_t>(attempt)));
  CampaignWorld cw;
  sim::RenderJob& job = cw.job;
  sim::WorldOptions& w = job.world;
  const bool dem = !dems.empty() && index % 6 == 5;
  cw.kind = dem ? "dem" : "procedural";
  w.seed = d.Seed();
  w.threads = 0;

  // Flight: altitude, speed and frame rate; references of N frames cover
  // about 0.6 of the along-track footprint (N/2 apart).
  sim::FlightOptions& f = job.flight;
  f.pattern = sim::FlightOptions::Pattern::kLine;
  // Log-uniform: as many worlds below 134 m (where the 640-pixel camera's
  // pixels reach the map's 0.25 m cells and sites can be judged at all) as above.
  f.altitude_agl_m = 60 * std::exp(d.U(0, std::log(5.0)));
  f.speed_mps = d.U(5, 12);
  job.frame_rate_hz = d.U(2.5, 6);
  f.heading_deg = d.U(0, 360);
  f.camera_tilt_deg = d.P(0.5) ? 0.0 : d.U(0, 8);
  f.attitude_wobble_deg = d.U(0.1, 0.5);
  job.frames = frames;
  const double step = f.speed_mps / job.frame_rate_hz;
  cw.frames_per_reference = std::clamp(static_cast<int>(std::lround(0.6 * kFootprintPerAltitude * f.altitude_agl_m / step)), 12, 40);
  cw.reference_stride = cw.frames_per_reference / 2;
  const double track = frames * step;
  const double h = f.heading_deg * M_PI / 180;
  f.start_east_m = -0.5 * track * std::sin(h);
  f.start_north_m = -0.5 * track * std::cos(h);
  job.camera = PinholeCamera::FromHorizontalFov(kWidth, kHeight, kHfovDeg);

  // Terrain: a square holding the track and the footprint around it in any
  // direction, at a resolution matched to the pixels (0.25 m up to 150 m).
  w.size_east_m = w.size_north_m = std::ceil((track + 2 * (0.9 * f.altitude_agl_m + 60)) / 10) * 10;
  w.resolution_m = std::clamp(std::round(f.altitude_agl_m / 600 / 0.05) * 0.05, 0.25, 0.5);
  if (dem) {
    const CampaignDem& src = dems[static_cast<size_t>(index / 6) % dems.size()];
    w.dem_path = src.path;
    // Within 2 km of the DEM's centre (1 deg of latitude is 111 km).
    w.origin.lat_deg = src.lat_deg + d.U(-2, 2) / 111.0;
    w.origin.lon_deg = src.lon_deg + d.U(-2, 2) / (111.0 * std::max(0.1, std::cos(src.lat_deg * M_PI / 180)));
    w.micro_relief_m = d.U(0.1, 0.4);  // a 30-90 m DEM is smooth: metre-scale relief on top
    w.micro_relief_wavelength_m = d.U(20, 50);
  } else {
    w.origin = {37.9150, -122.3370, 0.0};
    w.micro_relief_m = d.U(0.01, 0.06);
    w.micro_relief_wavelength_m = d.U(4, 12);
    auto& p = w.procedural;
    p.relief_m = d.U(5, 80);
    p.hill_wavelength_m = d.U(300, 1000);
    p.ridge_height_m = d.U(0, 30);
    p.ridge_wavelength_m = d.U(500, 1200);
    p.roughness_m = d.U(0.2, 1.2);
    p.roughness_wavelength_m = d.U(15, 50);
    // Plateaus and ramps scale with the world's area (the default world: 10 and 9 in 1 km^2).
    const double area = w.size_east_m * w.size_north_m / 1e6;
    p.plateaus = std::max(3, static_cast<int>(std::lround(d.U(8, 16) * area)));
    p.plateau_radius_min_m = d.U(12, 20);
    p.plateau_radius_max_m = p.plateau_radius_min_m + d.U(5, 20);
    p.ramps = std::max(1, static_cast<int>(std::lround(d.U(4, 10) * area)));
    p.ramp_size_m = d.U(40, 60);
  }
  const double area = w.size_east_m * w.size_north_m / 1e6;
  w.obstacles.buildings = static_cast<int>(std::lround(d.U(0, 15) * area));
  w.obstacles.trees = static_cast<int>(std::lround(d.U(20, 250) * area));
  w.obstacles.rocks = static_cast<int>(std::lround(d.U(50, 500) * area));
  w.appearance.roads = d.I(0, 6);
  w.appearance.field_size_m = d.U(40, 150);
  w.appearance.detail_contrast = d.U(0.06, 0.3);
  w.appearance.sun_azimuth_deg = d.U(0, 360);
  w.appearance.sun_elevation_deg = d.U(25, 75);
  w.target.enabled = false;

  // Image formation and renderer.
  sim::ImageOptions& im = job.image;
  im.noise_sigma = d.U(0.5, 3);
  im.blur_px = d.U(0, 2);
  im.vignetting = d.U(0, 0.5);
  im.exposure_drift = d.P(0.5) ? 0.0 : d.U(0, 0.1);
  im.exposure_period_s = d.U(10, 40);
  im.gain = d.U(0.75, 1.15);
  im.gamma = d.P(0.5) ? 1.0 : d.U(1.4, 2.2);
  im.bit_depth = d.P(0.25) ? 16 : 8;
  const double ss = d.U(0, 1);
  im.supersample = ss < 0.35 ? 1 : ss < 0.7 ? 2 : ss < 0.9 ? 3 : 4;
  im.texture_filter = d.P(0.3) ? "bilinear" : "trilinear";
  im.threads = 0;
  job.safe_mask.threads = 0;
  job.world_yaml = RenderJobToYaml(job);

  std::ostringstream s;
  s << cw.kind << " " << FormatFixed(f.altitude_agl_m, 0) << " m at " << FormatFixed(f.speed_mps, 1) << " m/s "
    << FormatFixed(job.frame_rate_hz, 1) << " fps, N " << cw.frames_per_reference << ", noise " << FormatFixed(im.noise_sigma, 1)
    << ", blur " << FormatFixed(im.blur_px, 1) << ", vignetting " << FormatFixed(im.vignetting, 2) << ", drift "
    << FormatFixed(im.exposure_drift, 2) << ", ss " << im.supersample << ", " << im.texture_filter << ", gamma "
    << FormatFixed(im.gamma, 2) << ", " << im.bit_depth << " bit";
  cw.summary = s.str();
  TD_RETURN_IF_ERROR(job.Validate());
  return cw;
}

namespace {

struct WorldResult {
  int index = 0;
  int redraws = 0;
  std::string summary, kind, error, dir;
  double render_s = 0, eval_s = 0;
  EvalDepthSummary depth;
  LandingTruthSummary landing;
};

// A site's slope error in its own sigmas (NaN without a sigma).
double SlopeErrSigmas(const SiteComparison& c) {
  return c.map.slope_sigma_deg > 0 ? (c.map.slope_deg - c.truth_slope_deg) / c.map.slope_sigma_deg : NAN;
}

struct Pool {
  int candidates = 0, false_safe = 0, safe_sites = 0, safe_found = 0;
  int resolved = 0, resolved_false_safe = 0, safe_resolved = 0;
  long estimated = 0, within1 = 0, within2 = 0;
  std::vector<double> hist;
  double bin_width = 0.25;
  std::vector<double> slope_sigmas, slope_err, rms_err, obstacle_err, obstacle_err_candidates, obstacle_sigmas_candidates;
  void Add(const WorldResult& r) {
    candidates += r.landing.candidates;
    false_safe += r.landing.false_safe;
    safe_sites += r.landing.truth_safe_sites;
    safe_found += r.landing.truth_safe_found;
    resolved += r.landing.resolved_candidates;
    resolved_false_safe += r.landing.resolved_false_safe;
    safe_resolved += r.landing.truth_safe_resolved;
    estimated += r.depth.estimated;
    within1 += r.depth.within1;
    within2 += r.depth.within2;
    bin_width = r.depth.sigma_bin_width;
    if (hist.size() < r.depth.sigma_hist.size()) hist.resize(r.depth.sigma_hist.size(), 0);
    for (size_t b = 0; b < r.depth.sigma_hist.size(); ++b) hist[b] += static_cast<double>(r.depth.sigma_hist[b]);
    for (const SiteComparison& c : r.landing.sites) {
      const double z = SlopeErrSigmas(c);
      if (std::isfinite(z)) slope_sigmas.push_back(z);
      slope_err.push_back(c.map.slope_deg - c.truth_slope_deg);
      rms_err.push_back(c.map.rms_m - c.truth_rms_m);
      obstacle_err.push_back(c.map.obstacle_m - c.truth_obstacle_m);
      if (c.candidate) obstacle_err_candidates.push_back(c.map.obstacle_m - c.truth_obstacle_m);
      if (c.candidate && c.map.obstacle_sigma_m > 0) {
        obstacle_sigmas_candidates.push_back((c.map.obstacle_m - c.truth_obstacle_m) / c.map.obstacle_sigma_m);
      }
    }
  }
};

void WriteQuantiles(Json& j, const char* key, std::vector<double> v) {
  j.Key(key).BeginObject().Key("n").Value(static_cast<double>(v.size()));
  j.Key("p5").Value(Quantile(v, 0.05, kNan)).Key("p50").Value(Quantile(v, 0.5, kNan));
  j.Key("p95").Value(Quantile(v, 0.95, kNan));
  j.Key("min").Value(v.empty() ? kNan : *std::min_element(v.begin(), v.end()));
  j.EndObject();
}

double Ratio(double a, double b) { return b > 0 ? a / b : NAN; }

std::string ReproduceCommand(const EvalCampaignOptions& o, int index) {
  std::ostringstream c;
  c << "touchdown eval campaign --seed " << o.seed << " --first " << index << " --worlds 1 --frames " << o.frames
    << " --poses " << o.poses;
  for (const CampaignDem& d : o.dems) c << " --dem " << d.path << "@" << FormatFixed(d.lat_deg, 6) << "," << FormatFixed(d.lon_deg, 6);
  c << " --out " << o.out_dir << "-world" << index;
  return c.str();
}

// Renders and judges one world; redraws a world that cannot be rendered.
WorldResult RunWorld(const EvalCampaignOptions& o, int index, const std::function<void(const std::string&)>& log) {
  WorldResult r;
  r.index = index;
  char name[32];
  std::snprintf(name, sizeof(name), "/worlds/%03d", index);
  r.dir = o.out_dir + name;
  std::error_code ec;
  fs::remove_all(r.dir, ec);
  const std::string seq = r.dir + "/seq";
  CampaignWorld cw;
  for (int attempt = 0;; ++attempt) {
    auto drawn = DrawCampaignWorld(o.seed, index, attempt, o.frames, o.dems);
    const auto t0 = std::chrono::steady_clock::now();
    Status st = drawn.status();
    if (drawn.ok()) {
      cw = std::move(*drawn);
      auto rendered = sim::RenderSequence(cw.job, seq, /*overwrite=*/true);
      st = rendered.status();
    }
    r.render_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (st.ok()) break;
    if (attempt >= o.max_redraws) {
      r.error = "cannot render after " + std::to_string(attempt + 1) + " draws: " + st.message();
      return r;
    }
    ++r.redraws;
    if (log) log("world " + std::to_string(index) + ": redrawn (" + st.message() + ")");
  }
  r.kind = cw.kind;
  r.summary = cw.summary;
  {
    std::ofstream(r.dir + "/world.yaml") << cw.job.world_yaml;
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::string poses = "truth";
  Status st = Status::Ok();
  if (o.poses == "window") {
    EvalMotionOptions mo;
    mo.sequence_dir = seq;
    mo.out_dir = r.dir + "/motion";
    mo.methods = {"window"};
    st = RunEvalMotion(mo, {});
    poses = mo.out_dir + "/poses_window.tum";
  }
  if (st.ok()) {
    EvalDepthOptions d;
    d.sequence_dir = seq;
    d.out_dir = r.dir + "/depth";
    d.poses = poses;
    d.frames_per_reference = cw.frames_per_reference;
    d.reference_stride = cw.reference_stride;
    d.peers = false;
    st = RunEvalDepth(d, {}, &r.depth).WithContext("eval depth");
  }
  if (st.ok()) {
    EvalLandingOptions l;
    l.sequence_dir = seq;
    l.out_dir = r.dir + "/landing";
    l.poses = poses;
    l.frames_per_reference = cw.frames_per_reference;
    l.reference_stride = cw.reference_stride;
    st = RunEvalLanding(l, {}, &r.landing).WithContext("eval landing");
  }
  r.eval_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!st.ok()) r.error = st.message();
  if (!o.keep_sequences) {
    fs::remove_all(seq + "/frames", ec);
    fs::remove_all(seq + "/truth/depth", ec);
  }
  return r;
}

void WriteWorldsCsv(const std::string& path, const std::vector<WorldResult>& results) {
  std::ofstream f(path);
  f << "index,kind,redraws,error,candidates,false_safe,truth_safe_sites,recall,within_1sigma,within_2sigma,"
       "median_rel_err,elev_rmse_m,slope_err_sigmas_p5,slope_err_sigmas_p95,render_s,eval_s,resolved_candidates,"
       "resolved_false_safe,resolved_recall,world\n";
  for (const WorldResult& r : results) {
    std::vector<double> z;
    for (const SiteComparison& c : r.landing.sites)
      if (std::isfinite(SlopeErrSigmas(c))) z.push_back(SlopeErrSigmas(c));
    std::string err = r.error;
    std::replace(err.begin(), err.end(), ',', ';');
    std::replace(err.begin(), err.end(), '\n', ' ');
    f << r.index << "," << r.kind << "," << r.redraws << "," << err << "," << r.landing.candidates << ","
      << r.landing.false_safe << "," << r.landing.truth_safe_sites << ","
      << Ratio(r.landing.truth_safe_found, r.landing.truth_safe_sites) << ","
      << Ratio(static_cast<double>(r.depth.within1), static_cast<double>(r.depth.estimated)) << ","
      << Ratio(static_cast<double>(r.depth.within2), static_cast<double>(r.depth.estimated)) << ","
      << r.depth.median_rel_err << "," << r.landing.elev_rmse_m << "," << Quantile(z, 0.05, kNan) << ","
      << Quantile(z, 0.95, kNan) << "," << FormatFixed(r.render_s, 1) << "," << FormatFixed(r.eval_s, 1) << ","
      << r.landing.resolved_candidates << "," << r.landing.resolved_false_safe << ","
      << Ratio(r.landing.truth_safe_resolved, r.landing.truth_safe_sites) << ",\"" << r.summary << "\"\n";
  }
}

// The worst sites: every false-safe candidate first (by how far its truth
// disc is past a limit), then the sites whose slope is furthest off in its sigmas.
void WriteWorstSites(const std::string& path, const std::vector<WorldResult>& results, Json* j) {
  struct Row {
    int world;
    const SiteComparison* c;
    double badness;
  };
  std::vector<Row> rows;
  const sim::SafeMaskOptions limits;
  for (const WorldResult& r : results)
    for (const SiteComparison& c : r.landing.sites) {
      double bad = std::abs(SlopeErrSigmas(c));
      if (!std::isfinite(bad)) bad = 0;
      if (c.candidate && !c.truth_safe) {
        bad = 1e6 + std::max({c.truth_slope_deg / limits.max_slope_deg, c.truth_rms_m / limits.max_rms_m,
                              c.truth_obstacle_m / limits.max_obstacle_m});
      }
      rows.push_back({r.index, &c, bad});
    }
  std::sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.badness > b.badness; });
  if (rows.size() > 5) rows.resize(5);
  std::ofstream f(path);
  f << "world,east_m,north_m,candidate,truth_safe,slope_deg,slope_sigma_deg,slope_err_sigmas,truth_slope_deg,rms_m,"
       "truth_rms_m,obstacle_m,truth_obstacle_m\n";
  j->Key("worst_sites").BeginArray();
  for (const Row& w : rows) {
    const SiteComparison& c = *w.c;
    f << w.world << "," << c.east_m << "," << c.north_m << "," << c.candidate << "," << c.truth_safe << ","
      << c.map.slope_deg << "," << c.map.slope_sigma_deg << "," << SlopeErrSigmas(c) << "," << c.truth_slope_deg << ","
      << c.map.rms_m << "," << c.truth_rms_m << "," << c.map.obstacle_m << "," << c.truth_obstacle_m << "\n";
    j->BeginObject().Key("world").Value(w.world).Key("east_m").Value(c.east_m).Key("north_m").Value(c.north_m);
    j->Key("candidate").Value(c.candidate).Key("truth_safe").Value(c.truth_safe);
    j->Key("slope_deg").Value(c.map.slope_deg).Key("slope_sigma_deg").Value(c.map.slope_sigma_deg);
    j->Key("truth_slope_deg").Value(c.truth_slope_deg).Key("rms_m").Value(c.map.rms_m).Key("truth_rms_m").Value(c.truth_rms_m);
    j->Key("obstacle_m").Value(c.map.obstacle_m).Key("truth_obstacle_m").Value(c.truth_obstacle_m).EndObject();
  }
  j->EndArray();
}

// Reliability diagram: the fraction of pixels within k sigma against k,
// beside a Gaussian's erf(k / sqrt 2).
void WritePlots(const std::string& dir, const Pool& p) {
  std::vector<std::pair<double, double>> measured, ideal;
  double total = 0;
  for (double c : p.hist) total += c;
  double cum = 0;
  for (size_t b = 0; b + 1 < p.hist.size(); ++b) {
    cum += p.hist[b];
    const double k = (b + 1) * p.bin_width;
    if (total > 0) measured.emplace_back(k, cum / total);
    ideal.emplace_back(k, std::erf(k / std::sqrt(2.0)));
  }
  const Status a = WritePlot(dir + "/reliability.png", "RMFPP depth: fraction within k sigma (all worlds)", "k",
                             "fraction of pixels with |e| <= k sigma", {{"measured", measured, {200, 60, 20}}, {"Gaussian", ideal, {30, 140, 30}}});
  if (!a.ok()) LOG(WARNING) << a.message();
  // Histogram of the normalised site-slope errors (density per unit), beside N(0, 1).
  const double lo = -8, hi = 8, width = 0.5;
  const int bins = static_cast<int>((hi - lo) / width);
  std::vector<double> counts(bins, 0);
  for (double z : p.slope_sigmas) counts[std::clamp(static_cast<int>((z - lo) / width), 0, bins - 1)] += 1;
  std::vector<std::pair<double, double>> hist, normal;
  const double n = static_cast<double>(p.slope_sigmas.size());
  for (int b = 0; b < bins; ++b) {
    const double x = lo + (b + 0.5) * width;
    hist.emplace_back(x, n > 0 ? counts[b] / (n * width) : 0);
    normal.emplace_back(x, std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI));
  }
  const Status b = WritePlot(dir + "/slope_err_sigmas.png", "site slope error / sigma (all worlds' judged sites)", "(map - truth) / sigma",
                             "density", {{"measured", hist, {200, 60, 20}}, {"N(0, 1)", normal, {30, 140, 30}}});
  if (!b.ok()) LOG(WARNING) << b.message();
}

}  // namespace

Status RunEvalCampaign(const EvalCampaignOptions& o, const std::function<void(int, int)>& progress,
                       const std::function<void(const std::string&)>& log) {
  TD_RETURN_IF_ERROR(o.Validate());
  TD_RETURN_IF_ERROR(CreateDirectories(o.out_dir + "/worlds"));
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<WorldResult> results;
  Pool pool;
  int failed = 0, redraws = 0, dem_worlds = 0;
  double min_w1 = 1, max_w1 = 0, min_w2 = 1, max_w2 = 0;
  for (int i = 0; i < o.worlds; ++i) {
    const int index = o.first + i;
    WorldResult r = RunWorld(o, index, log);
    redraws += r.redraws;
    if (!r.error.empty()) {
      ++failed;
      if (log) log("world " + std::to_string(index) + " FAILED: " + r.error + "\n  reproduce: " + ReproduceCommand(o, index));
    } else {
      pool.Add(r);
      dem_worlds += r.kind == "dem";
      const double w1 = Ratio(static_cast<double>(r.depth.within1), static_cast<double>(r.depth.estimated));
      const double w2 = Ratio(static_cast<double>(r.depth.within2), static_cast<double>(r.depth.estimated));
      if (std::isfinite(w1)) {
        min_w1 = std::min(min_w1, w1), max_w1 = std::max(max_w1, w1);
        min_w2 = std::min(min_w2, w2), max_w2 = std::max(max_w2, w2);
      }
      if (log) {
        log("world " + std::to_string(index) + " (" + r.summary + "): candidates " + std::to_string(r.landing.candidates) +
            ", false-safe " + std::to_string(r.landing.false_safe) + ", recall " +
            FormatFixed(Ratio(r.landing.truth_safe_found, r.landing.truth_safe_sites), 3) + " of " +
            std::to_string(r.landing.truth_safe_sites) + ", resolved " + std::to_string(r.landing.resolved_candidates) +
            " (false-safe " + std::to_string(r.landing.resolved_false_safe) + "), depth 1/2 sigma " + FormatFixed(w1, 2) + "/" + FormatFixed(w2, 2) + " (" +
            FormatFixed(r.render_s + r.eval_s, 0) + " s)");
      }
    }
    results.push_back(std::move(r));
    if (progress) progress(i + 1, o.worlds);
  }

  Json j;
  j.BeginObject();
  j.Key("seed").Value(static_cast<double>(o.seed)).Key("first").Value(o.first).Key("worlds").Value(o.worlds);
  j.Key("poses").Value(o.poses).Key("frames_per_world").Value(o.frames);
  j.Key("worlds_judged").Value(o.worlds - failed).Key("worlds_failed").Value(failed).Key("dem_worlds").Value(dem_worlds);
  j.Key("redraws").Value(redraws);
  j.Key("wall_s").Value(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  j.Key("candidates").Value(pool.candidates).Key("false_safe").Value(pool.false_safe);
  j.Key("truth_safe_sites").Value(pool.safe_sites);
  j.Key("recall").Value(Ratio(pool.safe_found, pool.safe_sites));
  // The candidates the map certifies for landing, its obstacles resolved (map::SiteQuality::resolved).
  j.Key("resolved").BeginObject().Key("candidates").Value(pool.resolved).Key("false_safe").Value(pool.resolved_false_safe);
  j.Key("recall").Value(Ratio(pool.safe_resolved, pool.safe_sites)).EndObject();
  j.Key("depth_pixels").Value(static_cast<double>(pool.estimated));
  j.Key("within_1sigma").Value(Ratio(static_cast<double>(pool.within1), static_cast<double>(pool.estimated)));
  j.Key("within_2sigma").Value(Ratio(static_cast<double>(pool.within2), static_cast<double>(pool.estimated)));
  const bool any = o.worlds - failed > 0;
  j.Key("within_1sigma_worst_worlds").BeginArray().Value(any ? min_w1 : NAN).Value(any ? max_w1 : NAN).EndArray();
  j.Key("within_2sigma_worst_worlds").BeginArray().Value(any ? min_w2 : NAN).Value(any ? max_w2 : NAN).EndArray();
  WriteQuantiles(j, "site_slope_err_sigmas", pool.slope_sigmas);
  WriteQuantiles(j, "site_slope_err_deg", pool.slope_err);
  WriteQuantiles(j, "site_rms_err_m", pool.rms_err);
  WriteQuantiles(j, "site_obstacle_err_m", pool.obstacle_err);
  WriteQuantiles(j, "candidate_obstacle_err_m", pool.obstacle_err_candidates);
  WriteQuantiles(j, "candidate_obstacle_err_sigmas", pool.obstacle_sigmas_candidates);  // issue 22: never under -2
  j.Key("failures").BeginArray();
  for (const WorldResult& r : results) {
    if (r.error.empty()) continue;
    j.BeginObject().Key("world").Value(r.index).Key("error").Value(r.error);
    j.Key("reproduce").Value(ReproduceCommand(o, r.index)).EndObject();
  }
  j.EndArray();
  WriteWorstSites(o.out_dir + "/worst_sites.csv", results, &j);
  j.EndObject();
  std::ofstream(o.out_dir + "/campaign.json") << j.str() << "\n";
  WriteWorldsCsv(o.out_dir + "/worlds.csv", results);
  WritePlots(o.out_dir, pool);
  return Status::Ok();
}

}  // namespace touchdown
