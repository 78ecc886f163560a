#include "daemon/eval/eval_altitude.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "daemon/eval/eval_depth.h"
#include "daemon/eval/eval_landing.h"
#include "daemon/eval/eval_motion.h"
#include "daemon/eval/plot.h"
#include "daemon/mission/landing_truth.h"
#include "daemon/mission/report.h"
#include "daemon/options/world_config.h"
#include "map/landing.h"
#include "modules/common/files.h"
#include "modules/common/stats.h"
#include "sim/render_sequence.h"

namespace touchdown {
namespace fs = std::filesystem;
namespace {

constexpr double kNan = NAN;
// median |e| of a zero-mean Gaussian, in its sigmas.
constexpr double kMedianAbsPerSigma = 0.6744897501960817;
constexpr double kMinPairDisparityPx = 2.0;

// Student's t, 97.5 % quantile, for the slope's 95 % interval with `dof` degrees of freedom.
double TQuantile975(int dof) {
  static const double t[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                             2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086};
  if (dof < 1) return kNan;
  return dof <= 20 ? t[dof - 1] : 1.96 + 2.4 / dof;  // within 0.01 of the exact value beyond 20
}

std::string AltDir(double alt) { return "alt_" + FormatFixed(alt, 0) + "m"; }

// Why a flight certified nothing, from what its map and its sites show.
std::string WhyNotCertified(const AltitudeRow& r, const map::LandingCriteria& lc, double finest_cell_m) {
  if (r.resolved > 0) return "yes";
  if (r.candidates > 0) {
    return "for a closer look only: through the map's " + FormatFixed(r.kernel_m, 2) + " m kernel a " +
           FormatFixed(lc.max_obstacle_m, 2) + " m obstacle " + FormatFixed(2 * lc.obstacle_min_radius_m, 2) + " m across reads " +
           FormatFixed(100 * r.narrowest_read_fraction, 0) + " % of its height (landing.obstacle_min_radius_m)";
  }
  if (r.pixel_footprint_m > finest_cell_m) {
    return "no: " + FormatFixed(r.pixel_footprint_m, 2) + " m pixels do not reach the " + FormatFixed(finest_cell_m, 2) +
           " m cells, which must vouch for a site (landing.min_fine_known_fraction)";
  }
  if (r.judged_sites == 0) {
    return "no: no site was seen whole enough to judge (" + FormatFixed(100 * r.fine_share, 0) +
           " % of the known pixels from the finest level; a block vouches with half its cells known)";
  }
  if (r.truth_safe_sites == 0) return "no: none of the " + std::to_string(r.judged_sites) + " sites judged is truth-safe";
  if (lc.slope_margin_sigmas * r.site_slope_sigma_deg >= lc.max_slope_deg) {
    return "no: site slope sigma " + FormatFixed(r.site_slope_sigma_deg, 2) + " deg x " +
           FormatFixed(lc.slope_margin_sigmas, 0) + " leaves nothing under " + FormatFixed(lc.max_slope_deg, 0) + " deg";
  }
  return "no: no site passed every term (landing/report.json: missed_by)";
}

// One flight of the sweep: `job` is the world's render job (read once), flown at `alt`.
AltitudeRow RunAltitude(const EvalAltitudeOptions& o, sim::RenderJob job, double alt,
                        const std::function<void(const std::string&)>& log) {
  AltitudeRow r;
  r.altitude_m = alt;
  sim::FlightOptions& f = job.flight;
  f.pattern = sim::FlightOptions::Pattern::kLine;
  f.altitude_agl_m = alt;
  f.speed_mps = o.speed_mps;
  job.frame_rate_hz = o.frame_rate_hz;
  const double step = o.speed_mps / o.frame_rate_hz;
  // Image top points forward: the along-track footprint is height / fy of the altitude.
  const double footprint = alt * job.camera.height() / job.camera.fy();
  const int n = o.span_s > 0 ? static_cast<int>(std::lround(o.span_s * o.frame_rate_hz))
                             : static_cast<int>(std::lround(o.span_fraction * footprint / step));
  r.frames_per_reference = std::clamp(n, 4, o.max_frames_per_reference);
  const int stride = std::max(1, r.frames_per_reference / 2);
  job.frames = std::max(r.frames_per_reference + (o.references - 1) * stride + 1,
                        static_cast<int>(std::ceil(o.min_track_m / step)) + 1);
  r.frames = job.frames;
  r.baseline_m = (r.frames_per_reference - 1) * step;
  const double fx = job.camera.fx();
  r.pixel_footprint_m = alt / fx;
  // The line through the world's centre along its heading, the terrain a square
  // holding it and the footprint around it (as the campaign's), cells matched to the pixels.
  const double track = job.frames * step, h = f.heading_deg * M_PI / 180;
  f.start_east_m = -0.5 * track * std::sin(h);
  f.start_north_m = -0.5 * track * std::cos(h);
  const double size = std::ceil((track + 2 * (0.9 * alt + 60)) / 10) * 10;
  job.world.size_east_m = std::max(job.world.size_east_m, size);
  job.world.size_north_m = std::max(job.world.size_north_m, size);
  // A terrain grid no coarser than the pixels (0.05 m steps, 0.1-0.5 m): a
  // coarser one renders low flights' images smooth between its posts, and
  // RMFPP's texture gate then finds nothing to match (at 50 m over 0.25 m
  // posts, 29 % of the pixels were textured; the images, not the method, failed).
  job.world.resolution_m = o.terrain_resolution_m > 0
                               ? o.terrain_resolution_m
                               : std::clamp(std::floor(r.pixel_footprint_m / 0.05 + 1e-9) * 0.05, 0.1, 0.5);
  job.world_yaml = RenderJobToYaml(job);

  const std::string dir = o.out_dir + "/" + AltDir(alt), seq = dir + "/seq";
  if (Status s = CreateDirectories(dir); !s.ok()) {
    r.error = s.message();
    return r;
  }
  if (Status s = WriteFileAtomically(dir + "/world.yaml", job.world_yaml); !s.ok()) {
    r.error = s.message();
    return r;
  }
  if (log) log(FormatFixed(alt, 0) + " m: rendering " + std::to_string(job.frames) + " frames, references of " +
               std::to_string(r.frames_per_reference) + " (baseline " + FormatFixed(r.baseline_m, 1) + " m)");
  auto rendered = sim::RenderSequence(job, seq, true);
  if (!rendered.ok()) {
    r.error = "render: " + rendered.status().message();
    return r;
  }
  std::string poses = "truth";
  Status st = Status::Ok();
  if (o.poses == "window") {
    EvalMotionOptions mo;
    mo.sequence_dir = seq;
    mo.out_dir = dir + "/motion";
    mo.methods = {"window"};
    st = RunEvalMotion(mo, {}).WithContext("eval motion");
    poses = mo.out_dir + "/poses_window.tum";
  }
  EvalDepthSummary depth;
  if (st.ok()) {
    EvalDepthOptions d;
    d.sequence_dir = seq;
    d.out_dir = dir + "/depth";
    d.poses = poses;
    d.frames_per_reference = r.frames_per_reference;
    d.reference_stride = stride;
    d.sgbm_baseline_m = o.sgbm_baseline_m;
    st = RunEvalDepth(d, {}, &depth).WithContext("eval depth");
  }
  LandingTruthSummary landing;
  EvalLandingOptions l;
  if (st.ok()) {
    l.sequence_dir = seq;
    l.out_dir = dir + "/landing";
    l.poses = poses;
    l.frames_per_reference = r.frames_per_reference;
    l.reference_stride = stride;
    st = RunEvalLanding(l, {}, &landing).WithContext("eval landing");
  }
  if (!o.keep_sequences) {
    std::error_code ec;
    fs::remove_all(seq + "/frames", ec);
    fs::remove_all(seq + "/truth/depth", ec);
  }
  if (!st.ok()) {
    r.error = st.message();
    return r;
  }
  r.range_m = depth.rmfpp.median_range_m;
  r.rmfpp_abs_err_m = depth.rmfpp.median_abs_err_m;
  r.rmfpp_sigma_m = depth.rmfpp.median_sigma_m;
  r.rmfpp_rel_err = depth.rmfpp.median_rel_err;
  r.sigma_ratio = r.rmfpp_abs_err_m / kMedianAbsPerSigma / r.rmfpp_sigma_m;
  r.sgbm_fixed_range_m = depth.sgbm_fixed.median_range_m;
  r.sgbm_fixed_baseline_m = depth.sgbm_fixed_baseline_m;
  r.sgbm_fixed_disparity_px = fx * r.sgbm_fixed_baseline_m / r.sgbm_fixed_range_m;
  r.sgbm_fixed_abs_err_m = depth.sgbm_fixed.median_abs_err_m;
  r.sgbm_dynamic_range_m = depth.sgbm_dynamic.median_range_m;
  r.sgbm_dynamic_abs_err_m = depth.sgbm_dynamic.median_abs_err_m;
  r.elev_rmse_m = landing.elev_rmse_m;
  std::vector<double> slope_sigma;
  for (const SiteComparison& c : landing.sites) slope_sigma.push_back(c.map.slope_sigma_deg);
  r.site_slope_sigma_deg = Median(slope_sigma, kNan);
  r.candidates = landing.candidates;
  r.judged_sites = static_cast<int>(landing.sites.size());
  r.false_safe = landing.false_safe;
  r.truth_safe_sites = landing.truth_safe_sites;
  r.recall = landing.truth_safe_sites ? static_cast<double>(landing.truth_safe_found) / landing.truth_safe_sites : kNan;
  r.fine_share = landing.level_share[0];
  r.fine_sigma_m = landing.level_sigma_median_m[0];
  r.smallest_obstacle_m = 3 * r.fine_sigma_m;
  r.resolved = landing.resolved_candidates;
  r.resolved_false_safe = landing.resolved_false_safe;
  r.resolved_recall = landing.truth_safe_sites ? static_cast<double>(landing.truth_safe_resolved) / landing.truth_safe_sites : kNan;
  std::vector<double> kernels;
  for (const SiteComparison& c : landing.sites)
    if (c.candidate && std::isfinite(c.map.obstacle_kernel_m)) kernels.push_back(c.map.obstacle_kernel_m);
  r.kernel_m = Median(kernels, kNan);
  r.narrowest_read_fraction = map::ObstacleReadFraction(r.kernel_m, l.landing.obstacle_min_radius_m);
  r.certifies = WhyNotCertified(r, l.landing, l.map.cell_size_m[0]);
  return r;
}

std::string Num(double v, int digits) { return std::isfinite(v) ? FormatFixed(v, digits) : "-"; }

void WriteCsv(const std::string& path, const std::vector<AltitudeRow>& rows) {
  std::ofstream f(path);
  f << "altitude_m,pixel_footprint_m,frames,frames_per_reference,baseline_m,sgbm_fixed_disparity_px,range_m,rmfpp_abs_err_m,rmfpp_sigma_m,"
       "rmfpp_rel_err,sigma_ratio,sgbm_fixed_range_m,sgbm_fixed_abs_err_m,sgbm_dynamic_range_m,sgbm_dynamic_abs_err_m,"
       "elev_rmse_m,site_slope_sigma_deg,judged_sites,candidates,false_safe,truth_safe_sites,recall,fine_share,fine_sigma_m,"
       "smallest_obstacle_m,resolved,resolved_false_safe,resolved_recall,kernel_m,narrowest_read_fraction,certifies,error\n";
  f.precision(6);
  for (const AltitudeRow& r : rows) {
    auto q = [](std::string s) {
      std::replace(s.begin(), s.end(), '"', '\'');
      return "\"" + s + "\"";
    };
    f << r.altitude_m << "," << r.pixel_footprint_m << "," << r.frames << "," << r.frames_per_reference << ","
      << r.baseline_m << "," << r.sgbm_fixed_disparity_px << "," << r.range_m << "," << r.rmfpp_abs_err_m << "," << r.rmfpp_sigma_m << "," << r.rmfpp_rel_err
      << "," << r.sigma_ratio << "," << r.sgbm_fixed_range_m << "," << r.sgbm_fixed_abs_err_m << ","
      << r.sgbm_dynamic_range_m << "," << r.sgbm_dynamic_abs_err_m << "," << r.elev_rmse_m << ","
      << r.site_slope_sigma_deg << "," << r.judged_sites << "," << r.candidates << "," << r.false_safe << "," << r.truth_safe_sites << ","
      << r.recall << "," << r.fine_share << "," << r.fine_sigma_m << "," << r.smallest_obstacle_m << "," << r.resolved << ","
      << r.resolved_false_safe << "," << r.resolved_recall << "," << r.kernel_m << "," << r.narrowest_read_fraction << ","
      << q(r.certifies) << "," << q(r.error) << "\n";
  }
}

// The README's table: altitude -> expected errors -> what the map can certify.
std::string MarkdownTable(const EvalAltitudeOptions& o, const std::vector<AltitudeRow>& rows,
                          const std::vector<std::pair<std::string, PowerLawFit>>& fits) {
  std::ostringstream m;
  m << "| AGL | pixel | reference: frames, baseline | range | RMFPP median abs error | RMFPP sigma (measured / claimed) | "
       "SGBM pair (baseline, disparity) | SGBM, whole baseline | map elev. RMSE | site slope sigma | "
       "candidates (false-safe), recall | resolved (false-safe), recall | smallest obstacle (3 sigma, 0.25 m cells) | certifies |\n";
  m << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const AltitudeRow& r : rows) {
    if (!r.error.empty()) {
      m << "| " << Num(r.altitude_m, 0) << " m | failed: " << r.error << " ||||||||||||\n";
      continue;
    }
    m << "| " << Num(r.altitude_m, 0) << " m | " << Num(r.pixel_footprint_m, 2) << " m | " << r.frames_per_reference << ", "
      << Num(r.baseline_m, 0) << " m | " << Num(r.range_m, 0) << " m | " << Num(100 * r.rmfpp_abs_err_m, 1) << " cm | "
      << Num(r.sigma_ratio, 2) << " | " << Num(r.sgbm_fixed_abs_err_m, 2) << " m (" << Num(r.sgbm_fixed_baseline_m, 1) << " m, "
      << Num(r.sgbm_fixed_disparity_px, 1) << " px) | " << Num(100 * r.sgbm_dynamic_abs_err_m, 1)
      << " cm | " << Num(r.elev_rmse_m, 3) << " m | " << Num(r.site_slope_sigma_deg, 2) << " deg | " << r.candidates << " ("
      << r.false_safe << "), " << Num(r.recall, 2) << " | " << r.resolved << " (" << r.resolved_false_safe << "), "
      << Num(r.resolved_recall, 2) << " | "
      << (r.fine_share >= 0.05 ? Num(r.smallest_obstacle_m, 2) + " m" : std::string("not seen at 0.25 m")) << " | "
      << r.certifies << " |\n";
  }
  m << "\nLog-log slope of the median absolute error against range (95 % interval; the " << FormatFixed(o.sgbm_baseline_m, 1)
    << " m pair over the altitudes where it has at least " << FormatFixed(kMinPairDisparityPx, 0) << " px of disparity):";
  for (const auto& [name, fit] : fits) {
    m << " " << name << " " << Num(fit.slope, 2) << " [" << Num(fit.lo, 2) << ", " << Num(fit.hi, 2) << "] (" << fit.points
      << " altitudes);";
  }
  m << "\n";
  return m.str();
}

}  // namespace

Status EvalAltitudeOptions::Validate() const {
  if (world_yaml.empty()) return Status::Error("eval altitude-sweep needs --world WORLD.yaml");
  if (altitudes_m.size() < 2 || altitudes_m.size() > 50) {
    return Status::Error("--altitudes needs 2 to 50 altitudes, got " + std::to_string(altitudes_m.size()));
  }
  for (double a : altitudes_m)
    if (!(a >= 10 && a <= 3000)) return Status::Error("--altitudes: each must be in [10, 3000] m" + Got(a));
  if (poses != "truth" && poses != "window") return Status::Error("--poses must be truth or window, got '" + poses + "'");
  if (!(speed_mps > 0 && speed_mps <= 100)) return Status::Error("--speed must be in (0, 100] m/s" + Got(speed_mps));
  if (!(frame_rate_hz > 0 && frame_rate_hz <= 60)) return Status::Error("--fps must be in (0, 60]" + Got(frame_rate_hz));
  if (!(span_fraction > 0 && span_fraction <= 1)) return Status::Error("--span-fraction must be in (0, 1]" + Got(span_fraction));
  if (!(span_s >= 0 && span_s <= 600)) return Status::Error("--span-s must be in [0, 600] (0: --span-fraction)" + Got(span_s));
  if (references < 1 || references > 50) return Status::Error("--references must be in [1, 50]" + Got(references));
  if (!(min_track_m >= 0 && min_track_m <= 20000)) return Status::Error("--min-track-m must be in [0, 20000]" + Got(min_track_m));
  if (max_frames_per_reference < 4 || max_frames_per_reference > 2000) {
    return Status::Error("--max-frames-per-reference must be in [4, 2000]" + Got(max_frames_per_reference));
  }
  if (!(terrain_resolution_m >= 0 && terrain_resolution_m <= 10)) {
    return Status::Error("--terrain-resolution-m must be in [0, 10] (0: matched to the pixels)" + Got(terrain_resolution_m));
  }
  if (!(sgbm_baseline_m > 0 && sgbm_baseline_m <= 100)) {
    return Status::Error("--sgbm-baseline must be in (0, 100] m" + Got(sgbm_baseline_m));
  }
  if (out_dir.empty()) return Status::Error("--out must not be empty");
  return Status::Ok();
}

PowerLawFit FitPowerLaw(const std::vector<double>& range_m, const std::vector<double>& err_m) {
  std::vector<double> x, y;
  for (size_t k = 0; k < std::min(range_m.size(), err_m.size()); ++k)
    if (range_m[k] > 0 && err_m[k] > 0 && std::isfinite(range_m[k]) && std::isfinite(err_m[k])) {
      x.push_back(std::log(range_m[k]));
      y.push_back(std::log(err_m[k]));
    }
  PowerLawFit f;
  f.points = static_cast<int>(x.size());
  f.slope = f.lo = f.hi = kNan;
  if (f.points < 2) return f;
  const double n = f.points;
  double mx = 0, my = 0;
  for (size_t k = 0; k < x.size(); ++k) mx += x[k] / n, my += y[k] / n;
  double sxx = 0, sxy = 0;
  for (size_t k = 0; k < x.size(); ++k) sxx += (x[k] - mx) * (x[k] - mx), sxy += (x[k] - mx) * (y[k] - my);
  if (!(sxx > 0)) return f;
  f.slope = sxy / sxx;
  if (f.points < 3) return f;  // two points: a slope, no interval
  double ssr = 0;
  for (size_t k = 0; k < x.size(); ++k) {
    const double e = y[k] - (my + f.slope * (x[k] - mx));
    ssr += e * e;
  }
  const double se = std::sqrt(ssr / (n - 2) / sxx), t = TQuantile975(f.points - 2);
  f.lo = f.slope - t * se;
  f.hi = f.slope + t * se;
  return f;
}

Status RunEvalAltitudeSweep(const EvalAltitudeOptions& o, const std::function<void(int, int)>& progress,
                            const std::function<void(const std::string&)>& log, std::vector<AltitudeRow>* rows_out) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto world = LoadRenderJob(o.world_yaml);  // a bad world fails before any flight
  if (!world.ok()) return world.status();
  if (!o.dem_path.empty()) world->world.dem_path = o.dem_path;
  TD_RETURN_IF_ERROR(CreateDirectories(o.out_dir));
  std::vector<double> alts = o.altitudes_m;
  std::sort(alts.begin(), alts.end());
  std::vector<AltitudeRow> rows;
  for (size_t i = 0; i < alts.size(); ++i) {
    rows.push_back(RunAltitude(o, *world, alts[i], log));
    const AltitudeRow& r = rows.back();
    if (log) {
      if (!r.error.empty()) log(FormatFixed(r.altitude_m, 0) + " m FAILED: " + r.error);
      else
        log(FormatFixed(r.altitude_m, 0) + " m: range " + Num(r.range_m, 1) + " m, RMFPP |e| " + Num(100 * r.rmfpp_abs_err_m, 2) +
            " cm (sigma ratio " + Num(r.sigma_ratio, 2) + "), SGBM pair " + Num(100 * r.sgbm_fixed_abs_err_m, 1) +
            " cm, dynamic " + Num(100 * r.sgbm_dynamic_abs_err_m, 1) + " cm; elev RMSE " + Num(r.elev_rmse_m, 3) +
            " m, candidates " + std::to_string(r.candidates) + ", recall " + Num(r.recall, 2) + "; certifies " + r.certifies);
    }
    if (progress) progress(static_cast<int>(i + 1), static_cast<int>(alts.size()));
  }
  std::vector<double> range, rmfpp, fixed_range, fixed, dyn_range, dyn;
  for (const AltitudeRow& r : rows) {
    if (!r.error.empty()) continue;
    range.push_back(r.range_m), rmfpp.push_back(r.rmfpp_abs_err_m);
    // The carried pair only where it still has disparity to measure: below
    // 2 px its matcher returns the disparity range's edges, not a range law.
    if (r.sgbm_fixed_disparity_px >= kMinPairDisparityPx) {
      fixed_range.push_back(r.sgbm_fixed_range_m), fixed.push_back(r.sgbm_fixed_abs_err_m);
    }
    dyn_range.push_back(r.sgbm_dynamic_range_m), dyn.push_back(r.sgbm_dynamic_abs_err_m);
  }
  const std::vector<std::pair<std::string, PowerLawFit>> fits = {{"rmfpp", FitPowerLaw(range, rmfpp)},
                                                                 {"sgbm_fixed", FitPowerLaw(fixed_range, fixed)},
                                                                 {"sgbm_dynamic", FitPowerLaw(dyn_range, dyn)}};
  int failed = 0;
  Json j;
  j.BeginObject();
  j.Key("world").Value(o.world_yaml).Key("poses").Value(o.poses).Key("speed_mps").Value(o.speed_mps);
  j.Key("frame_rate_hz").Value(o.frame_rate_hz);
  if (o.span_s > 0) j.Key("span_s").Value(o.span_s);
  else j.Key("span_fraction").Value(o.span_fraction);
  j.Key("sgbm_baseline_m").Value(o.sgbm_baseline_m);
  j.Key("fits").BeginObject();
  for (const auto& [name, fit] : fits) {
    j.Key(name).BeginObject().Key("slope").Value(fit.slope).Key("ci95").BeginArray().Value(fit.lo).Value(fit.hi).EndArray();
    j.Key("altitudes").Value(fit.points).EndObject();
  }
  j.EndObject();
  j.Key("altitudes").BeginArray();
  for (const AltitudeRow& r : rows) {
    failed += !r.error.empty();
    j.BeginObject().Key("altitude_m").Value(r.altitude_m);
    if (!r.error.empty()) {
      j.Key("error").Value(r.error).EndObject();
      continue;
    }
    j.Key("pixel_footprint_m").Value(r.pixel_footprint_m).Key("frames").Value(r.frames);
    j.Key("frames_per_reference").Value(r.frames_per_reference).Key("baseline_m").Value(r.baseline_m);
    j.Key("range_m").Value(r.range_m);
    j.Key("rmfpp").BeginObject().Key("median_abs_err_m").Value(r.rmfpp_abs_err_m).Key("median_sigma_m").Value(r.rmfpp_sigma_m);
    j.Key("median_rel_err").Value(r.rmfpp_rel_err).Key("sigma_ratio").Value(r.sigma_ratio).EndObject();
    j.Key("sgbm_fixed").BeginObject().Key("median_range_m").Value(r.sgbm_fixed_range_m);
    j.Key("baseline_m").Value(r.sgbm_fixed_baseline_m).Key("disparity_px").Value(r.sgbm_fixed_disparity_px);
    j.Key("median_abs_err_m").Value(r.sgbm_fixed_abs_err_m).EndObject();
    j.Key("sgbm_dynamic").BeginObject().Key("median_range_m").Value(r.sgbm_dynamic_range_m);
    j.Key("median_abs_err_m").Value(r.sgbm_dynamic_abs_err_m).EndObject();
    j.Key("elev_rmse_m").Value(r.elev_rmse_m).Key("site_slope_sigma_deg").Value(r.site_slope_sigma_deg);
    j.Key("judged_sites").Value(r.judged_sites).Key("candidates").Value(r.candidates).Key("false_safe").Value(r.false_safe);
    j.Key("truth_safe_sites").Value(r.truth_safe_sites).Key("recall").Value(r.recall);
    j.Key("fine_share").Value(r.fine_share).Key("fine_sigma_m").Value(r.fine_sigma_m);
    j.Key("smallest_obstacle_m").Value(r.smallest_obstacle_m);
    j.Key("resolved").Value(r.resolved).Key("resolved_false_safe").Value(r.resolved_false_safe);
    j.Key("resolved_recall").Value(r.resolved_recall).Key("kernel_m").Value(r.kernel_m);
    j.Key("narrowest_read_fraction").Value(r.narrowest_read_fraction).Key("certifies").Value(r.certifies).EndObject();
  }
  j.EndArray();
  j.Key("altitudes_failed").Value(failed);
  j.EndObject();
  TD_RETURN_IF_ERROR(WriteFileAtomically(o.out_dir + "/altitude_sweep.json", j.str() + "\n"));
  WriteCsv(o.out_dir + "/altitude_sweep.csv", rows);
  TD_RETURN_IF_ERROR(WriteFileAtomically(o.out_dir + "/altitude_sweep.md", MarkdownTable(o, rows, fits)));
  // Fig. 3.2's axes: log range against log error (log10 of the range on x).
  auto series = [&](const std::vector<double>& x, const std::vector<double>& y) {
    std::vector<std::pair<double, double>> p;
    for (size_t k = 0; k < x.size(); ++k)
      if (x[k] > 0 && y[k] > 0 && std::isfinite(x[k]) && std::isfinite(y[k])) p.emplace_back(std::log10(x[k]), y[k]);
    return p;
  };
  std::vector<double> sigma;
  for (const AltitudeRow& r : rows)
    if (r.error.empty()) sigma.push_back(r.rmfpp_sigma_m * kMedianAbsPerSigma);
  const Status plotted =
      WritePlot(o.out_dir + "/error_vs_range.png", "median absolute depth error vs range (" + o.poses + " poses)", "log10 range [m]",
                "median |z - z_true| [m]",
                {{"RMFPP", series(range, rmfpp), {200, 60, 20}},
                 {"RMFPP claimed (0.674 sigma)", series(range, sigma), {200, 160, 120}},
                 {"SGBM whole baseline", series(dyn_range, dyn), {30, 140, 30}},
                 {"SGBM " + FormatFixed(o.sgbm_baseline_m, 1) + " m pair", series(fixed_range, fixed), {30, 30, 200}}},
                PlotOptions{true, false});
  if (!plotted.ok()) return plotted;
  if (rows_out) *rows_out = rows;
  if (failed == static_cast<int>(rows.size())) return Status::Error("eval altitude-sweep: every altitude failed (first: " + rows[0].error + ")");
  return Status::Ok();
}

}  // namespace touchdown
