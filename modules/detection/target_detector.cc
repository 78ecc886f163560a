#include "modules/detection/target_detector.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "modules/common/image.h"
#include "modules/common/stats.h"

namespace touchdown::detection {
namespace {

constexpr int kMaxLevels = 6;
constexpr double kLevelSquareLo = 6, kLevelSquareHi = 12;  // square size [level px] each level handles

// Lattice score with the seed's branch and bound (see the header).
class Scorer {
 public:
  Scorer(const TargetSpec& t, double sigma)
      : nx_(t.inner_x()), ny_(t.inner_y()), r_(std::max(nx_, ny_) - 1), side_(2 * r_ + 1),
        inv2s2_(1 / (2 * sigma * sigma)), cut2_(9 * sigma * sigma), g_(static_cast<size_t>(side_ * side_)),
        gw_(static_cast<size_t>(side_ * side_)) {}

  int radius() const { return r_; }

  // Scores m corners whose lattice coordinates `map(j)` come nearest the seed
  // first. Returns f (best placement), or -1 when pruned: the sum so far plus
  // the corners left is below `tau`, or not above `best`. `weight(j)` (the
  // corner's response) only chooses the placement: the board's inner
  // X-corners respond more strongly than the T-junctions along its border,
  // which would otherwise tie with a placement shifted by one square.
  template <typename Map, typename Weight>
  double Score(int m, const Map& map, const Weight& weight, double tau, double best, bool prune, Eigen::Vector2i* placement) {
    std::fill(g_.begin(), g_.end(), 0.0f);
    std::fill(gw_.begin(), gw_.end(), 0.0f);
    double sum = 0;
    for (int j = 0; j < m; ++j) {
      const Eigen::Vector2d l = map(j);
      const double iu = std::round(l.x()), iv = std::round(l.y());
      if (std::abs(iu) <= r_ && std::abs(iv) <= r_) {
        const double d2 = (l.x() - iu) * (l.x() - iu) + (l.y() - iv) * (l.y() - iv);
        if (d2 < cut2_) {
          const float c = static_cast<float>(std::exp(-d2 * inv2s2_));
          const size_t k = static_cast<size_t>((static_cast<int>(iv) + r_) * side_ + static_cast<int>(iu) + r_);
          if (c > g_[k]) {
            sum += c - g_[k];
            g_[k] = c;
            gw_[k] = c * weight(j);
          }
        }
      }
      if (prune) {
        const double upper = sum + (m - j - 1);
        if (upper < tau || upper <= best) return -1;
      }
    }
    return BestPlacement(placement);
  }

  // Lattice points of the placement whose cell scored (for refinement / inliers).
  bool InPlacement(const Eigen::Vector2i& pl, int iu, int iv, bool transposed) const {
    const int w = transposed ? ny_ : nx_, h = transposed ? nx_ : ny_;
    return iu >= pl.x() && iu < pl.x() + w && iv >= pl.y() && iv < pl.y() + h;
  }
  bool last_transposed() const { return transposed_; }

 private:
  // The nx x ny (or ny x nx) window of lattice points containing the seed
  // (0, 0) with the largest response-weighted sum; returns its plain sum f.
  double BestPlacement(Eigen::Vector2i* placement) {
    const int s = side_ + 1;
    auto integrate = [&](const std::vector<float>& g, std::vector<double>* prefix) {
      prefix->assign(static_cast<size_t>(s * s), 0.0);
      for (int v = 0; v < side_; ++v)
        for (int u = 0; u < side_; ++u)
          (*prefix)[static_cast<size_t>((v + 1) * s + u + 1)] = g[static_cast<size_t>(v * side_ + u)] +
                                                               (*prefix)[static_cast<size_t>(v * s + u + 1)] +
                                                               (*prefix)[static_cast<size_t>((v + 1) * s + u)] -
                                                               (*prefix)[static_cast<size_t>(v * s + u)];
    };
    integrate(g_, &prefix_);
    integrate(gw_, &prefix_w_);
    auto box = [&](const std::vector<double>& p, int u0, int v0, int w, int h) {  // window's first lattice point
      const int a = u0 + r_, b = v0 + r_;
      return p[static_cast<size_t>((b + h) * s + a + w)] - p[static_cast<size_t>(b * s + a + w)] -
             p[static_cast<size_t>((b + h) * s + a)] + p[static_cast<size_t>(b * s + a)];
    };
    double best_w = -1, f = -1;
    for (int t = 0; t < (nx_ == ny_ ? 1 : 2); ++t) {
      const int w = t ? ny_ : nx_, h = t ? nx_ : ny_;
      for (int v0 = -(h - 1); v0 <= 0; ++v0)
        for (int u0 = -(w - 1); u0 <= 0; ++u0) {
          const double fw = box(prefix_w_, u0, v0, w, h);
          if (fw > best_w) {
            best_w = fw;
            f = box(prefix_, u0, v0, w, h);
            if (placement) *placement = Eigen::Vector2i(u0, v0);
            transposed_ = t == 1;
          }
        }
    }
    return f;
  }

  int nx_, ny_, r_, side_;
  double inv2s2_, cut2_;
  std::vector<float> g_, gw_;
  std::vector<double> prefix_, prefix_w_;
  bool transposed_ = false;
};

// Saddle response -det(H) from separable Gaussian-derivative kernels; local maxima.
std::vector<Corner> SaddleCorners(const cv::Mat& level_img, int level, const DetectorOptions& o) {
  std::vector<Corner> out;
  if (level_img.cols < 8 || level_img.rows < 8) return out;
  // Buffers reused between calls (per thread and level): fresh multi-megabyte
  // allocations cost more in page faults than the filtering itself.
  struct Work {
    cv::Mat b, xx, yy, xy, s, dil;
  };
  thread_local Work work[kMaxLevels];
  Work& w = work[std::clamp(level, 0, kMaxLevels - 1)];
  cv::Mat &b = w.b, &xx = w.xx, &yy = w.yy, &xy = w.xy;
  cv::GaussianBlur(level_img, b, cv::Size(7, 7), 1.0);
  cv::Sobel(b, xx, CV_32F, 2, 0, 3);
  cv::Sobel(b, yy, CV_32F, 0, 2, 3);
  cv::Sobel(b, xy, CV_32F, 1, 1, 3);
  w.s.create(b.size(), CV_32F);
  cv::Mat& s = w.s;
  for (int y = 0; y < s.rows; ++y) {
    const float* a = xx.ptr<float>(y);
    const float* c = yy.ptr<float>(y);
    const float* d = xy.ptr<float>(y);
    float* r = s.ptr<float>(y);
    for (int x = 0; x < s.cols; ++x) r[x] = (d[x] * d[x] - a[x] * c[x]) * (1.0f / 256);  // Sobel gains 4 x 4, squared
  }
  cv::Mat& dil = w.dil;
  cv::dilate(s, dil, cv::Mat());
  const float floor_v = static_cast<float>(o.min_corner_response);
  const int border = 3;
  for (int y = border; y < s.rows - border; ++y) {
    const float* r = s.ptr<float>(y);
    const float* m = dil.ptr<float>(y);
    for (int x = border; x < s.cols - border; ++x) {
      if (r[x] >= floor_v && r[x] >= m[x]) {
        Corner c;
        c.px = Eigen::Vector2d(x, y);
        c.response = r[x];
        c.level = level;
        out.push_back(c);
      }
    }
  }
  const size_t keep = static_cast<size_t>(o.max_corners);
  if (out.size() > keep) {
    std::nth_element(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(keep), out.end(),
                     [](const Corner& a, const Corner& b) { return a.response > b.response; });
    out.resize(keep);
  }
  std::sort(out.begin(), out.end(), [](const Corner& a, const Corner& b) { return a.response > b.response; });
  const double scale = std::ldexp(1.0, level);
  for (Corner& c : out) {  // quadratic peak per axis, then to full-resolution pixels
    const int x = static_cast<int>(c.px.x()), y = static_cast<int>(c.px.y());
    auto peak = [](float l, float m, float r) {
      const float den = l - 2 * m + r;
      return den < 0 ? std::clamp(0.5f * (l - r) / den, -0.5f, 0.5f) : 0.0f;
    };
    const double dx = peak(s.at<float>(y, x - 1), s.at<float>(y, x), s.at<float>(y, x + 1));
    const double dy = peak(s.at<float>(y - 1, x), s.at<float>(y, x), s.at<float>(y + 1, x));
    const Eigen::Vector2f pol(xy.at<float>(y, x), 0.5f * (yy.at<float>(y, x) - xx.at<float>(y, x)));
    c.polarity = pol.norm() > 0 ? Eigen::Vector2f(pol / pol.norm()) : Eigen::Vector2f::Zero();
    const double lx = x + dx, ly = y + dy;
    c.px = Eigen::Vector2d(lx * scale, ly * scale);  // pyrDown keeps pixel 2x at level-1 pixel x
    // Ring test on the blurred level image, radius 2.5 level px (squares span 6-12 there).
    float ring[16];
    for (int k = 0; k < 16; ++k) {
      const double a = k * M_PI / 8;
      const float sx = static_cast<float>(lx + 2.5 * std::cos(a)), sy = static_cast<float>(ly + 2.5 * std::sin(a));
      const int ix = std::clamp(static_cast<int>(std::floor(sx)), 0, b.cols - 2), iy = std::clamp(static_cast<int>(std::floor(sy)), 0, b.rows - 2);
      const float fx = std::clamp(sx - ix, 0.0f, 1.0f), fy = std::clamp(sy - iy, 0.0f, 1.0f);
      const float* r0 = b.ptr<float>(iy);
      const float* r1 = b.ptr<float>(iy + 1);
      ring[k] = (1 - fy) * ((1 - fx) * r0[ix] + fx * r0[ix + 1]) + fy * ((1 - fx) * r1[ix] + fx * r1[ix + 1]);
    }
    float sum = 0, diff = 0;
    for (int k = 0; k < 4; ++k) sum += std::abs(ring[k] + ring[k + 8] - ring[k + 4] - ring[k + 12]);
    for (int k = 0; k < 8; ++k) diff += std::abs(ring[k] - ring[k + 8]);
    c.ring = std::max(0.0f, sum - diff);
  }
  return out;
}

// Normalised DLT: H with H * [lattice; 1] ~ [point; 1].
std::optional<Eigen::Matrix3d> FitHomography(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to) {
  const int n = static_cast<int>(from.size());
  if (n < 5) return std::nullopt;
  auto normaliser = [](const std::vector<Eigen::Vector2d>& p) {
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const auto& q : p) c += q;
    c /= static_cast<double>(p.size());
    double d = 0;
    for (const auto& q : p) d += (q - c).norm();
    d = d / static_cast<double>(p.size());
    const double k = d > 1e-12 ? std::sqrt(2.0) / d : 1.0;
    Eigen::Matrix3d T;
    T << k, 0, -k * c.x(), 0, k, -k * c.y(), 0, 0, 1;
    return T;
  };
  const Eigen::Matrix3d Ta = normaliser(from), Tb = normaliser(to);
  Eigen::MatrixXd A(2 * n, 9);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d a = Ta * from[static_cast<size_t>(i)].homogeneous();
    const Eigen::Vector3d b = Tb * to[static_cast<size_t>(i)].homogeneous();
    A.row(2 * i) << 0, 0, 0, -b.z() * a.transpose(), b.y() * a.transpose();
    A.row(2 * i + 1) << b.z() * a.transpose(), 0, 0, 0, -b.x() * a.transpose();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::VectorXd h = svd.matrixV().col(8);
  if (svd.singularValues()(7) < 1e-9 * svd.singularValues()(0)) return std::nullopt;  // degenerate (collinear)
  Eigen::Matrix3d H;
  H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), h(8);
  H = Tb.inverse() * H * Ta;
  if (!H.allFinite() || std::abs(H(2, 2)) < 1e-15) return std::nullopt;
  return H / H(2, 2);
}

// One level's (or the rectified) search. Points are in the search plane
// (pixels, or ground metres when stamped); `pixels` are their image positions.
struct Search {
  const DetectorOptions& o;
  Scorer& scorer;
  const std::vector<Eigen::Vector2d>& pts;
  const std::vector<float>& weights;  // corner ring responses
  const std::vector<Eigen::Vector2f>& polarity;
  std::vector<std::vector<int>> local;  // per seed: other points by distance
  std::vector<std::vector<double>> local_d;
  int64_t hypotheses = 0, pruned = 0;

  double best = -1;
  int best_seed = -1;
  Eigen::Matrix3d best_h = Eigen::Matrix3d::Identity();  // lattice (seed at 0) -> plane, affine or projective
  Eigen::Vector2i best_pl = Eigen::Vector2i::Zero();
  bool best_t = false;

  Search(const DetectorOptions& options, Scorer& s, const std::vector<Eigen::Vector2d>& points,
         const std::vector<float>& responses, const std::vector<Eigen::Vector2f>& polarities, double max_radius)
      : o(options), scorer(s), pts(points), weights(responses), polarity(polarities) {
    const size_t n = pts.size();
    local.resize(n);
    local_d.resize(n);
    std::vector<std::pair<double, int>> tmp;
    for (size_t i = 0; i < n; ++i) {
      tmp.clear();
      for (size_t j = 0; j < n; ++j) {
        const double d = (pts[j] - pts[i]).norm();
        if (d <= max_radius) tmp.emplace_back(d, static_cast<int>(j));  // includes the seed itself (d = 0)
      }
      std::sort(tmp.begin(), tmp.end());
      for (const auto& [d, j] : tmp) {
        local[i].push_back(j);
        local_d[i].push_back(d);
      }
    }
  }

  int CountWithin(int seed, double radius) const {
    const auto& d = local_d[static_cast<size_t>(seed)];
    return static_cast<int>(std::upper_bound(d.begin(), d.end(), radius) - d.begin());
  }

  // Scores hypothesis H (lattice -> plane, seed at lattice 0) over the seed's points within `radius`.
  void Try(int seed, const Eigen::Matrix3d& H, double radius, bool prune) {
    ++hypotheses;
    const Eigen::Matrix3d Hinv = H.inverse();
    const auto& loc = local[static_cast<size_t>(seed)];
    const int m = CountWithin(seed, radius);
    Eigen::Vector2i pl = Eigen::Vector2i::Zero();
    const double f = scorer.Score(
        m,
        [&](int j) {
          const size_t k = static_cast<size_t>(loc[static_cast<size_t>(j)]);
          const Eigen::Vector3d l3 = Hinv * pts[k].homogeneous();
          const Eigen::Vector2d l = l3.head<2>() / l3.z();
          // Polarity must alternate with the lattice parity, as on a checkerboard.
          const bool even = ((std::lround(l.x()) + std::lround(l.y())) & 1) == 0;
          const bool same = polarity[k].dot(polarity[static_cast<size_t>(seed)]) > 0;
          return same == even ? l : Eigen::Vector2d(1e9, 1e9);
        },
        [&](int j) { return weights[static_cast<size_t>(loc[static_cast<size_t>(j)])]; }, o.tau, prune ? best : -1, prune, &pl);
    if (f < 0) {
      ++pruned;
      return;
    }
    if (f > best) {
      best = f;
      best_seed = seed;
      best_h = H;
      best_pl = pl;
      best_t = scorer.last_transposed();
    }
  }

  // Inlier lattice correspondences of the best hypothesis within distance q.
  void Inliers(double q, std::vector<Eigen::Vector2d>* lattice, std::vector<int>* idx) const {
    lattice->clear();
    idx->clear();
    if (best_seed < 0) return;
    const Eigen::Matrix3d Hinv = best_h.inverse();
    std::vector<double> cell_best;
    for (int j : local[static_cast<size_t>(best_seed)]) {
      const Eigen::Vector3d l3 = Hinv * pts[static_cast<size_t>(j)].homogeneous();
      const Eigen::Vector2d l = l3.head<2>() / l3.z();
      const int iu = static_cast<int>(std::lround(l.x())), iv = static_cast<int>(std::lround(l.y()));
      if (!scorer.InPlacement(best_pl, iu, iv, best_t)) continue;
      if ((l - Eigen::Vector2d(iu, iv)).norm() > q) continue;
      const bool even = ((iu + iv) & 1) == 0;
      if ((polarity[static_cast<size_t>(j)].dot(polarity[static_cast<size_t>(best_seed)]) > 0) != even) continue;
      // One corner per lattice point: keep the nearest.
      bool dup = false;
      for (size_t k = 0; k < lattice->size(); ++k) {
        if ((*lattice)[k] == Eigen::Vector2d(iu, iv)) {
          dup = true;
          const Eigen::Vector3d o3 = Hinv * pts[static_cast<size_t>((*idx)[k])].homogeneous();
          if ((l - Eigen::Vector2d(iu, iv)).norm() < (o3.head<2>() / o3.z() - Eigen::Vector2d(iu, iv)).norm()) (*idx)[k] = j;
        }
      }
      if (!dup) {
        lattice->emplace_back(iu, iv);
        idx->push_back(j);
      }
    }
  }

  // Full homography from the best hypothesis's inliers, rescored (twice).
  void Refine(double radius) {
    for (int it = 0; it < 2 && best_seed >= 0; ++it) {
      std::vector<Eigen::Vector2d> lat;
      std::vector<int> idx;
      Inliers(0.35, &lat, &idx);
      std::vector<Eigen::Vector2d> to;
      for (int j : idx) to.push_back(pts[static_cast<size_t>(j)]);
      const auto H = FitHomography(lat, to);
      if (!H) return;
      const double before = best;
      best = -1;  // rescore the refined model alone
      const int seed = best_seed;
      const Eigen::Matrix3d keep_h = best_h;
      const Eigen::Vector2i keep_pl = best_pl;
      const bool keep_t = best_t;
      Try(seed, *H, radius, false);
      if (best < before) {  // refinement did not help: keep the previous model
        best = before;
        best_h = keep_h;
        best_pl = keep_pl;
        best_t = keep_t;
        return;
      }
    }
  }
};

Eigen::Matrix3d Affine(const Eigen::Vector2d& p, const Eigen::Vector2d& u, const Eigen::Vector2d& v) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  H.block<2, 1>(0, 0) = u;
  H.block<2, 1>(0, 1) = v;
  H.block<2, 1>(0, 2) = p;
  return H;
}

}  // namespace

Status TargetSpec::Validate() const {
  if (squares_x < 3 || squares_y < 3 || squares_x > 20 || squares_y > 20) {
    return Status::Error("target squares must be 3..20 per side, got " + std::to_string(squares_x) + "x" + std::to_string(squares_y));
  }
  if (!(square_m > 0 && std::isfinite(square_m))) return Status::Error("target.square_m must be > 0" + Got(square_m));
  return Status::Ok();
}

Status DetectorOptions::Validate() const {
  TD_RETURN_IF_ERROR(target.Validate());
  if (!(min_square_px >= 3 && max_square_px >= min_square_px && max_square_px <= 400)) {
    return Status::Error("detector square size range must satisfy 3 <= min <= max <= 400 px, got " + std::to_string(min_square_px) + ".." +
                         std::to_string(max_square_px));
  }
  if (!(sigma > 0 && sigma <= 0.3)) return Status::Error("detector.sigma must be in (0, 0.3] lattice units" + Got(sigma));
  if (!(tau >= 0 && tau <= target.inner_x() * target.inner_y())) {
    return Status::Error("detector.tau must be in [0, " + std::to_string(target.inner_x() * target.inner_y()) + "]" + Got(tau));
  }
  if (!(inlier_q > 0 && inlier_q <= 0.5)) return Status::Error("detector.inlier_q must be in (0, 0.5]" + Got(inlier_q));
  if (!(quality_w > 0)) return Status::Error("detector.quality_w must be > 0" + Got(quality_w));
  if (max_corners < 10 || max_corners > 5000) return Status::Error("detector.max_corners must be in [10, 5000]" + Got(max_corners));
  if (!(min_corner_response >= 0)) return Status::Error("detector.min_corner_response must be >= 0" + Got(min_corner_response));
  if (!(rotation_step_deg > 0 && rotation_step_deg <= 10)) return Status::Error("detector.rotation_step_deg must be in (0, 10]" + Got(rotation_step_deg));
  return Status::Ok();
}

StatusOr<std::vector<Corner>> TargetDetector::Corners(const cv::Mat& image, int level) const {
  TD_RETURN_IF_ERROR(ValidateMonoImage(image));
  if (level < 0 || level >= kMaxLevels) return Status::Error("detector: pyramid level out of range");
  cv::Mat img = ToFloatGrey(image);
  for (int l = 0; l < level; ++l) {
    cv::Mat down;
    cv::pyrDown(img, down);
    img = down;
  }
  return SaddleCorners(img, level, o_);
}

StatusOr<Detection> TargetDetector::Detect(const cv::Mat& image, const GroundStamp* stamp) const {
  TD_RETURN_IF_ERROR(o_.Validate());
  if (image.empty()) return Status::Error("detector: empty image");
  if (image.channels() != 1) {
    return Status::Error("detector: expected a single-channel (grey) image, got " + std::to_string(image.channels()) + " channels");
  }
  TD_RETURN_IF_ERROR(ValidateMonoImage(image));
  if (static_cast<int64_t>(image.cols) * image.rows > o_.max_pixels) {
    return Status::Error("detector: image " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                         " exceeds the " + std::to_string(o_.max_pixels) + "-pixel limit");
  }
  Detection det;
  const int n_inner = o_.target.inner_x() * o_.target.inner_y();
  Scorer scorer(o_.target, o_.sigma);
  const int R = scorer.radius();

  // Square-size range [px]: given, or from the stamp (camera footprint at the image centre and corners).
  double sq_lo = o_.min_square_px, sq_hi = o_.max_square_px;
  if (stamp) {
    double lo = 1e9, hi = 0;
    const PinholeCamera& cam = stamp->camera;
    for (const Eigen::Vector2d& px : {Eigen::Vector2d(cam.width() / 2.0, cam.height() / 2.0), Eigen::Vector2d(0, 0),
                                       Eigen::Vector2d(cam.width(), 0), Eigen::Vector2d(0, cam.height()),
                                       Eigen::Vector2d(cam.width(), cam.height())}) {
      const Eigen::Vector3d ray = stamp->world_from_cam.R * cam.Unproject(px);
      if (ray.z() >= -1e-6) continue;  // above the horizon
      const double t = (stamp->ground_z_m - stamp->world_from_cam.t.z()) / ray.z();
      if (t <= 0) continue;
      const double depth = t;  // ray has z_cam = 1, so t is the depth along the optical axis
      const double s = cam.fx() * o_.target.square_m / depth;
      lo = std::min(lo, s);
      hi = std::max(hi, s);
    }
    if (hi <= 0) return det;  // the camera does not see the ground plane
    sq_lo = std::max(3.0, lo * 0.65);
    sq_hi = std::min(400.0, hi * 1.35);
  }

  std::vector<Eigen::Vector2d> best_lattice;  // inliers' lattice points (best level)
  // Pyramid levels covering [sq_lo, sq_hi] (buffers reused between calls, see SaddleCorners).
  thread_local cv::Mat pyramid[kMaxLevels];
  image.convertTo(pyramid[0], CV_32F, image.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
  cv::Mat level_img = pyramid[0];
  for (int level = 0; level < kMaxLevels; ++level) {
    const double scale = std::ldexp(1.0, level);
    const double lo = level == 0 ? sq_lo : std::max(sq_lo, kLevelSquareLo * scale);
    const double hi = std::min(sq_hi, kLevelSquareHi * scale);
    const bool last = sq_hi <= kLevelSquareHi * scale;
    const double top = last ? sq_hi : hi;
    if (lo <= top) {
      const std::vector<Corner> corners = SaddleCorners(level_img, level, o_);
      det.corners += static_cast<int>(corners.size());
      std::vector<Eigen::Vector2d> px;
      std::vector<float> resp;
      std::vector<Eigen::Vector2f> pol;
      for (const Corner& c : corners) {
        if (!(c.ring > 0)) continue;  // not an X-junction (edge, T-junction, blob)
        px.push_back(c.px);
        resp.push_back(c.ring);
        pol.push_back(c.polarity);
      }
      std::vector<Eigen::Vector2d> plane = px;  // search plane: pixels, or ground metres
      std::vector<bool> on_ground(px.size(), true);
      if (stamp) {
        for (size_t i = 0; i < px.size(); ++i) {
          const Eigen::Vector3d ray = stamp->world_from_cam.R * stamp->camera.Unproject(px[i]);
          const double t = ray.z() < -1e-9 ? (stamp->ground_z_m - stamp->world_from_cam.t.z()) / ray.z() : -1;
          on_ground[i] = t > 0;
          plane[i] = t > 0 ? Eigen::Vector2d((stamp->world_from_cam.t + t * ray).head<2>()) : Eigen::Vector2d(1e12, 1e12 + i);
        }
      }
      const double s_max = stamp ? o_.target.square_m : top;
      const double radius = (R + 0.5) * 2 * s_max * 1.5;
      Search search(o_, scorer, plane, resp, pol, radius);
      if (stamp) {
        const double s = o_.target.square_m;
        const double rho = (R + 0.5) * std::sqrt(2.0) * s * 1.05;
        const int steps = std::max(1, static_cast<int>(std::round(90.0 / o_.rotation_step_deg)));
        for (size_t i = 0; i < plane.size(); ++i) {
          if (!on_ground[i]) continue;
          for (int k = 0; k < steps; ++k) {
            const double th = (k * 90.0 / steps) * M_PI / 180;
            const Eigen::Vector2d u(std::cos(th) * s, std::sin(th) * s), v(-std::sin(th) * s, std::cos(th) * s);
            search.Try(static_cast<int>(i), Affine(plane[i], u, v), rho, o_.prune);
          }
        }
        search.Refine(rho);
      } else {
        const double dmin = 0.6 * lo, dmax = 1.5 * top;
        for (size_t i = 0; i < plane.size(); ++i) {
          // The seed's nearest neighbours at a plausible square spacing.
          std::vector<int> nb;
          const auto& loc = search.local[i];
          for (size_t k = 0; k < loc.size() && nb.size() < 8; ++k) {
            const double d = search.local_d[i][k];
            if (d >= dmin && d <= dmax) nb.push_back(loc[k]);
          }
          for (size_t a = 0; a < nb.size(); ++a)
            for (size_t b = a + 1; b < nb.size(); ++b) {
              Eigen::Vector2d u = plane[static_cast<size_t>(nb[a])] - plane[i], v = plane[static_cast<size_t>(nb[b])] - plane[i];
              const double cr = u.x() * v.y() - u.y() * v.x();
              if (cr < 0) std::swap(u, v);
              const double nu = u.norm(), nv = v.norm();
              const double cosang = u.dot(v) / (nu * nv);
              if (std::abs(cosang) > 0.57 || nu > 1.67 * nv || nv > 1.67 * nu) continue;
              search.Try(static_cast<int>(i), Affine(plane[i], u, v), (R + 0.5) * (nu + nv) * 1.15, o_.prune);
            }
        }
        search.Refine((R + 0.5) * 2 * top * 1.15);
      }
      det.hypotheses += search.hypotheses;
      det.pruned += search.pruned;
      if (search.best > det.score) {
        det.score = search.best;
        det.best_seed = search.best_seed;
        det.best_level = level;
        std::vector<int> idx;
        search.Inliers(o_.inlier_q, &best_lattice, &idx);
        det.inlier_px.clear();
        for (int j : idx) det.inlier_px.push_back(px[static_cast<size_t>(j)]);
        det.inliers = static_cast<int>(idx.size());
        det.lattice_to_image = search.best_h;
        if (!stamp) {
          const Eigen::Matrix3d& H = search.best_h;
          det.square_px = 0.5 * (H.block<2, 1>(0, 0).norm() + H.block<2, 1>(0, 1).norm()) / std::max(std::abs(H(2, 2)), 1e-12);
        }
      }
    }
    if (last || level + 1 >= kMaxLevels) break;
    if (level_img.cols < 16 || level_img.rows < 16) break;
    cv::pyrDown(level_img, pyramid[level + 1]);
    level_img = pyramid[level + 1];
  }
  det.found = det.score >= o_.tau && det.inliers > 0;
  if (det.inliers > 0) {
    // The seed's median, taken in board coordinates (so perspective does not
    // bias it): the median lattice point of the inliers, mapped to the image
    // by the homography fitted to them; per-axis pixel medians when too few.
    auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      const size_t n = v.size();
      return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
    };
    std::vector<double> us, vs, xs, ys;
    for (size_t i = 0; i < det.inlier_px.size(); ++i) {
      us.push_back(best_lattice[i].x());
      vs.push_back(best_lattice[i].y());
      xs.push_back(det.inlier_px[i].x());
      ys.push_back(det.inlier_px[i].y());
    }
    det.px = Eigen::Vector2d(median(xs), median(ys));
    if (const auto H = FitHomography(best_lattice, det.inlier_px)) {
      const Eigen::Vector3d c = *H * Eigen::Vector3d(median(us), median(vs), 1);
      if (c.allFinite() && std::abs(c.z()) > 1e-12) det.px = c.head<2>() / c.z();
    }
  }
  const double e = std::max(det.score, 0.0) - n_inner;
  det.quality = 1 - std::exp(-e * e / (2 * o_.quality_w * o_.quality_w));
  return det;
}

std::optional<Eigen::Vector3d> LocateInWorld(const Detection& d, const cv::Mat& depth, const PinholeCamera& camera,
                                             const Rigid3d& world_from_cam) {
  if (depth.empty() || depth.type() != CV_32FC1) return std::nullopt;
  std::vector<double> x, y, z;
  for (const Eigen::Vector2d& p : d.inlier_px) {
    const int u = static_cast<int>(std::lround(p.x())), v = static_cast<int>(std::lround(p.y()));
    if (u < 0 || v < 0 || u >= depth.cols || v >= depth.rows) continue;
    const float dep = depth.at<float>(v, u);
    if (!std::isfinite(dep) || dep <= 0) continue;
    const Eigen::Vector3d w = world_from_cam * (camera.Unproject(p) * dep);
    x.push_back(w.x());
    y.push_back(w.y());
    z.push_back(w.z());
  }
  if (x.empty()) return std::nullopt;
  return Eigen::Vector3d(Median(std::move(x)), Median(std::move(y)), Median(std::move(z)));
}

}  // namespace touchdown::detection
