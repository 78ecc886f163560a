#include "daemon/eval/eval_target.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iostream>
#include <random>

#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <glog/logging.h>

#include "daemon/eval/plot.h"
#include "daemon/mission/report.h"
#include "sim/renderer.h"
#include "sim/target_paste.h"
#include "sim/trajectory.h"
#include "sim/world.h"

namespace touchdown {
namespace fs = std::filesystem;

Status EvalTargetOptions::Validate() const {
  if (images < 20 || images > 100000) return Status::Error("--synthetic must be in [20, 100000]");
  if (width < 64 || height < 64 || width > 4096 || height > 4096) return Status::Error("image size must be 64..4096");
  if (world_views < 0 || world_views > 1000) return Status::Error("world views must be in [0, 1000]");
  return detector.Validate();
}

namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a) { return std::chrono::duration<double, std::milli>(Clock::now() - a).count(); }

struct Sample {
  bool positive = false;
  double square_px = 0;
  double score = 0, score_stamped = 0;  // best f (tau = 0)
  bool located = false, located_stamped = false;  // best hypothesis at the truth
  bool peer_found = false, peer_located = false;
};

struct Roc {
  std::vector<std::pair<double, double>> points;  // (fpr, tpr), tau descending
  double auc = 0, tpr_at_1pct = 0, tau_at_1pct = 0;
};

// A positive counts at tau when its best hypothesis is at the target and f >= tau;
// a negative is a false detection when f >= tau.
Roc MakeRoc(const std::vector<Sample>& s, bool stamped, double tau_max) {
  Roc r;
  int np = 0, nn = 0;
  for (const auto& x : s) (x.positive ? np : nn)++;
  r.points.emplace_back(0.0, 0.0);
  for (double tau = tau_max; tau >= -1e-9; tau -= 0.05) {
    int tp = 0, fp = 0;
    for (const auto& x : s) {
      const double f = stamped ? x.score_stamped : x.score;
      const bool loc = stamped ? x.located_stamped : x.located;
      if (f < tau) continue;
      if (x.positive && loc) ++tp;
      if (!x.positive) ++fp;
    }
    const double fpr = nn ? static_cast<double>(fp) / nn : 0, tpr = np ? static_cast<double>(tp) / np : 0;
    r.points.emplace_back(fpr, tpr);
    if (fpr <= 0.01 && tpr >= r.tpr_at_1pct) {  // tau descending: ends at the most permissive such tau
      r.tpr_at_1pct = tpr;
      r.tau_at_1pct = tau;
    }
  }
  r.points.emplace_back(1.0, r.points.back().second);
  r.points.emplace_back(1.0, 1.0);
  for (size_t i = 1; i < r.points.size(); ++i) {
    r.auc += (r.points[i].first - r.points[i - 1].first) * 0.5 * (r.points[i].second + r.points[i - 1].second);
  }
  return r;
}

}  // namespace

Status RunEvalTarget(const EvalTargetOptions& o, const std::function<void(int, int)>& progress) {
  TD_RETURN_IF_ERROR(o.Validate());
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) return Status::Error(o.out_dir + ": cannot create (" + ec.message() + ")");

  // Procedural terrain with the world's own target near one corner.
  sim::WorldOptions wo;
  wo.seed = o.seed;
  wo.size_east_m = wo.size_north_m = 800;
  wo.target.enabled = true;
  wo.target.east_m = 280;
  wo.target.north_m = 280;
  wo.target.squares_x = o.detector.target.squares_x;
  wo.target.squares_y = o.detector.target.squares_y;
  wo.target.square_m = o.detector.target.square_m;
  wo.target.yaw_deg = 23;
  LOG(INFO) << "eval target: building an 800 m world";
  auto world_or = sim::World::Build(wo);
  if (!world_or.ok()) return world_or.status();
  const sim::World& world = **world_or;
  const PinholeCamera camera = PinholeCamera::FromHorizontalFov(o.width, o.height, o.hfov_deg);
  sim::ImageOptions io;
  io.noise_sigma = 0;  // noise is added per image below, after any paste
  const sim::Renderer renderer(world, camera, io);

  detection::DetectorOptions dopt = o.detector;
  dopt.tau = 0;  // record every image's best score; the ROC sweeps tau
  const detection::TargetDetector detector(dopt);
  sim::TargetViewOptions vo;
  vo.squares_x = dopt.target.squares_x;
  vo.squares_y = dopt.target.squares_y;
  vo.square_m = dopt.target.square_m;
  vo.min_square_px = 6;
  vo.max_square_px = 40;
  vo.max_tilt_deg = 20;

  std::mt19937_64 rng(o.seed * 7919 + 1);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<Sample> samples;
  double ms_det = 0, ms_stamped = 0, ms_peer = 0;
  const double half = 0.5 * wo.size_east_m - 120;
  for (int k = 0; k < o.images; ++k) {
    // A terrain view away from the world's target.
    double x = 0, y = 0;
    do {
      x = (2 * u01(rng) - 1) * half;
      y = (2 * u01(rng) - 1) * half;
    } while (std::hypot(x - wo.target.east_m, y - wo.target.north_m) < 150);
    const double ground = world.HeightAt(x, y);
    const double agl = 40 + 110 * u01(rng);
    const Rigid3d world_from_cam = sim::LookingDown({x, y, ground + agl}, 2 * M_PI * u01(rng), 10 * M_PI / 180 * u01(rng), 2 * M_PI * u01(rng));
    sim::Renderer::Output r = renderer.Render(world_from_cam, 0, 0);
    cv::Mat img = r.image;
    Sample s;
    s.positive = k % 2 == 0;
    std::optional<sim::TargetView> view;
    if (s.positive) {
      view = sim::RandomTargetView(camera, vo, rng);
      if (!view) return Status::Error("eval target: could not place a target view");
      const double dark = 15 + 60 * u01(rng), light = std::min(250.0, dark + 90 + 100 * u01(rng));
      sim::PasteTarget(*view, vo, dark, light, &img);
      s.square_px = view->square_px;
    }
    // Optics blur and sensor noise on every image alike.
    const double blur = 0.3 + 0.9 * u01(rng), noise = 1 + 3 * u01(rng);
    cv::GaussianBlur(img, img, cv::Size(0, 0), blur);
    cv::Mat n(img.size(), CV_32F), f;
    cv::randn(n, 0, noise);
    img.convertTo(f, CV_32F);
    f += n;
    f.convertTo(img, CV_8U);
    if (k < 4 || o.save_images) cv::imwrite(o.out_dir + "/sample_" + std::to_string(k) + (s.positive ? "_target" : "_none") + ".png", img);

    const double tol_px = s.positive ? std::max(3.0, 0.75 * view->square_px) : 0;
    auto t0 = Clock::now();
    auto d = detector.Detect(img);
    ms_det += Ms(t0);
    if (!d.ok()) return d.status();
    s.score = d->score;
    s.located = s.positive && d->inliers > 0 && (d->px - view->centre_px).norm() <= tol_px;
    // With the motion stamp: the virtual camera over the board, or the render camera over the terrain.
    detection::GroundStamp stamp;
    stamp.camera = camera;
    stamp.world_from_cam = s.positive ? view->world_from_cam : world_from_cam;
    stamp.ground_z_m = s.positive ? 0.0 : ground;
    t0 = Clock::now();
    auto ds = detector.Detect(img, &stamp);
    ms_stamped += Ms(t0);
    if (!ds.ok()) return ds.status();
    s.score_stamped = ds->score;
    s.located_stamped = s.positive && ds->inliers > 0 && (ds->px - view->centre_px).norm() <= tol_px;
    if (o.peer) {
      std::vector<cv::Point2f> corners;
      t0 = Clock::now();
      s.peer_found = cv::findChessboardCornersSB(img, cv::Size(dopt.target.inner_x(), dopt.target.inner_y()), corners, 0);
      ms_peer += Ms(t0);
      if (s.peer_found && s.positive && !corners.empty()) {
        Eigen::Vector2d c = Eigen::Vector2d::Zero();
        for (const auto& p : corners) c += Eigen::Vector2d(p.x, p.y);
        c /= static_cast<double>(corners.size());
        s.peer_located = (c - view->centre_px).norm() <= tol_px;
      }
    }
    samples.push_back(s);
    if (progress) progress(k + 1, o.images);
  }

  {
    std::ofstream csv(o.out_dir + "/samples.csv");
    csv << "index,positive,square_px,score,located,score_stamped,located_stamped,peer_found,peer_located\n";
    for (size_t k = 0; k < samples.size(); ++k) {
      const Sample& s = samples[k];
      csv << k << "," << s.positive << "," << s.square_px << "," << s.score << "," << s.located << "," << s.score_stamped << ","
          << s.located_stamped << "," << s.peer_found << "," << s.peer_located << "\n";
    }
  }
  const double n_inner = dopt.target.inner_x() * dopt.target.inner_y();
  const Roc roc = MakeRoc(samples, false, n_inner), roc_s = MakeRoc(samples, true, n_inner);
  int np = 0, nn = 0, peer_tp = 0, peer_fp = 0, tp_default = 0, fp_default = 0, tp_default_s = 0, fp_default_s = 0;
  for (const auto& s : samples) {
    (s.positive ? np : nn)++;
    if (s.positive && s.peer_located) ++peer_tp;
    if (!s.positive && s.peer_found) ++peer_fp;
    if (s.score >= o.detector.tau) {
      if (s.positive) tp_default += s.located ? 1 : 0;
      else ++fp_default;
    }
    if (s.score_stamped >= o.detector.tau) {
      if (s.positive) tp_default_s += s.located_stamped ? 1 : 0;
      else ++fp_default_s;
    }
  }
  const double peer_tpr = np ? static_cast<double>(peer_tp) / np : 0, peer_fpr = nn ? static_cast<double>(peer_fp) / nn : 0;
  // The peer has one operating point: its ROC is (0,0) - (fpr, tpr) - (1,1).
  const double peer_auc = 0.5 * peer_fpr * peer_tpr + (1 - peer_fpr) * 0.5 * (peer_tpr + 1);

  // TPR by apparent square size (the scale range is where detectors differ).
  std::vector<std::pair<double, double>> by_size;
  for (double lo : {6.0, 9.0, 14.0, 21.0, 30.0}) {
    const double hi = lo * 1.5;
    int n = 0, t = 0;
    for (const auto& s : samples)
      if (s.positive && s.square_px >= lo && s.square_px < hi) {
        ++n;
        t += (s.located && s.score >= roc.tau_at_1pct) ? 1 : 0;
      }
    if (n) by_size.emplace_back(lo, static_cast<double>(t) / n);
  }

  // The world's own target seen from above, located with the truth depth.
  std::vector<double> loc_err;
  int world_found = 0;
  const detection::TargetDetector world_detector(o.detector);  // the configured tau
  for (int k = 0; k < o.world_views; ++k) {
    const double tx = wo.target.east_m + (2 * u01(rng) - 1) * 12, ty = wo.target.north_m + (2 * u01(rng) - 1) * 12;
    const double gz = world.HeightAt(wo.target.east_m, wo.target.north_m);
    const Rigid3d world_from_cam = sim::LookingDown({tx, ty, gz + 30 + 50 * u01(rng)}, 2 * M_PI * u01(rng), 8 * M_PI / 180 * u01(rng), 2 * M_PI * u01(rng));
    sim::Renderer::Output r = renderer.Render(world_from_cam, 0, 1000 + static_cast<uint64_t>(k));
    detection::GroundStamp stamp{camera, world_from_cam, gz};
    auto d = world_detector.Detect(r.image, &stamp);
    if (!d.ok()) return d.status();
    if (!d->found) continue;
    ++world_found;
    const auto w = detection::LocateInWorld(*d, r.depth, camera, world_from_cam);
    if (w) loc_err.push_back(std::hypot(w->x() - wo.target.east_m, w->y() - wo.target.north_m));
  }
  std::sort(loc_err.begin(), loc_err.end());

  // ROC plot.
  std::vector<PlotSeries> series = {{"detector (no stamp)", roc.points, cv::Scalar(200, 60, 20)},
                                    {"detector (motion stamp)", roc_s.points, cv::Scalar(40, 160, 40)}};
  if (o.peer) series.push_back({"findChessboardCornersSB", {{0, 0}, {peer_fpr, peer_tpr}, {1, 1}}, cv::Scalar(30, 30, 220)});
  cv::imwrite(o.out_dir + "/roc.png", LinePlot("target detector ROC over tau", "false positive rate", "true positive rate", series, false));

  const int n = o.images;
  Json j;
  j.BeginObject();
  j.Key("images").Value(n).Key("positives").Value(np).Key("negatives").Value(nn);
  j.Key("square_px_range").BeginArray().Value(vo.min_square_px).Value(vo.max_square_px).EndArray();
  j.Key("max_tilt_deg").Value(vo.max_tilt_deg);
  j.Key("tpr_at_fpr_1pct").Value(roc.tpr_at_1pct).Key("auc").Value(roc.auc).Key("ms_per_image").Value(ms_det / n);
  j.Key("tau_at_fpr_1pct").Value(roc.tau_at_1pct);
  j.Key("methods").BeginObject();
  auto method = [&](const std::string& name, const Roc& r, double ms, int tp_d, int fp_d) {
    j.Key(name).BeginObject();
    j.Key("tpr_at_fpr_1pct").Value(r.tpr_at_1pct).Key("auc").Value(r.auc).Key("ms_per_image").Value(ms / n);
    j.Key("tau_at_fpr_1pct").Value(r.tau_at_1pct);
    j.Key("default_tau").Value(o.detector.tau);
    j.Key("tpr_at_default_tau").Value(np ? static_cast<double>(tp_d) / np : 0.0);
    j.Key("fpr_at_default_tau").Value(nn ? static_cast<double>(fp_d) / nn : 0.0);
    j.Key("roc").BeginArray();
    for (const auto& [f, t] : r.points) j.BeginArray().Value(f).Value(t).EndArray();
    j.EndArray();
    j.EndObject();
  };
  method("detector", roc, ms_det, tp_default, fp_default);
  method("detector_stamped", roc_s, ms_stamped, tp_default_s, fp_default_s);
  if (o.peer) {
    j.Key("opencv_findChessboardCornersSB").BeginObject();
    j.Key("tpr").Value(peer_tpr).Key("fpr").Value(peer_fpr);
    j.Key("tpr_at_fpr_1pct").Value(peer_fpr <= 0.01 ? peer_tpr : 0.0).Key("auc").Value(peer_auc);
    j.Key("ms_per_image").Value(ms_peer / n);
    j.EndObject();
  }
  j.EndObject();
  j.Key("tpr_by_square_px").BeginArray();
  for (const auto& [lo, t] : by_size) j.BeginArray().Value(lo).Value(lo * 1.5).Value(t).EndArray();
  j.EndArray();
  j.Key("world_location").BeginObject();
  j.Key("views").Value(o.world_views).Key("found").Value(world_found);
  j.Key("median_error_m").Value(loc_err.empty() ? NAN : loc_err[loc_err.size() / 2]);
  j.Key("max_error_m").Value(loc_err.empty() ? NAN : loc_err.back());
  j.EndObject();
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  std::ostringstream line;
  line << "eval target: detector TPR " << roc.tpr_at_1pct << " at FPR <= 1 % (tau " << roc.tau_at_1pct << "), AUC " << roc.auc
       << ", " << ms_det / n << " ms/image; stamped TPR " << roc_s.tpr_at_1pct << ", " << ms_stamped / n << " ms/image";
  if (o.peer) line << "; findChessboardCornersSB TPR " << peer_tpr << " FPR " << peer_fpr << ", " << ms_peer / n << " ms/image";
  line << "; world target found " << world_found << "/" << o.world_views << ", median location error "
       << (loc_err.empty() ? NAN : loc_err[loc_err.size() / 2]) << " m";
  LOG(INFO) << line.str();
  LOG(INFO) << "eval target: wrote " << o.out_dir << "/report.json";
  return Status::Ok();
}

}  // namespace touchdown
