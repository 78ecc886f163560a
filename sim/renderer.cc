#include "sim/renderer.h"

#include <cmath>
#include <limits>
#include <random>
#include <tuple>
#include <sstream>

#include "modules/common/parallel.h"
#include "sim/noise.h"

namespace touchdown::sim {
namespace {
// 65536 standard normal samples (fixed seed): per-pixel noise by table
// lookup costs ~1 ns instead of ~20 for std::normal_distribution.
const std::vector<float>& GaussianTable() {
  static const std::vector<float> table = [] {
    std::vector<float> t(65536);
    std::mt19937_64 rng(12345);
    std::normal_distribution<double> n(0, 1);
    for (float& x : t) x = static_cast<float>(n(rng));
    return t;
  }();
  return table;
}
}  // namespace

Status ImageOptions::Validate() const {
  std::ostringstream e;
  if (!(noise_sigma >= 0 && noise_sigma <= 100)) e << "image.noise_sigma must be in [0, 100], got " << noise_sigma;
  else if (!(exposure_drift >= 0 && exposure_drift <= 0.5)) e << "image.exposure_drift must be in [0, 0.5], got " << exposure_drift;
  else if (!(exposure_period_s > 0)) e << "image.exposure_period_s must be > 0, got " << exposure_period_s;
  else if (!(vignetting >= 0 && vignetting <= 0.9)) e << "image.vignetting must be in [0, 0.9], got " << vignetting;
  else if (!(gain > 0 && gain <= 10)) e << "image.gain must be in (0, 10], got " << gain;
  else if (!(blur_px >= 0 && blur_px <= 4)) e << "image.blur_px must be in [0, 4], got " << blur_px;
  else if (bit_depth != 8 && bit_depth != 16) e << "image.bit_depth must be 8 or 16, got " << bit_depth;
  else if (supersample < 1 || supersample > 4) e << "image.supersample must be in [1, 4], got " << supersample;
  else if (texture_filter != "trilinear" && texture_filter != "bilinear") e << "image.texture_filter must be trilinear or bilinear, got '" << texture_filter << "'";
  else if (!(gamma >= 0.3 && gamma <= 3)) e << "image.gamma must be in [0.3, 3], got " << gamma;
  else if (threads < 0 || threads > 256) e << "image.threads must be in [0, 256], got " << threads;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

Renderer::Renderer(const World& world, const PinholeCamera& camera, const ImageOptions& options)
    : world_(world), camera_(camera), options_(options) {
  const int w = camera.width(), h = camera.height();
  rays_.resize(static_cast<size_t>(w) * h);
  vignette_.resize(rays_.size());
  const double cx = camera.K()(0, 2), cy = camera.K()(1, 2);
  const double r_corner2 = std::max({cx * cx + cy * cy, (w - 1 - cx) * (w - 1 - cx) + cy * cy,
                                     cx * cx + (h - 1 - cy) * (h - 1 - cy),
                                     (w - 1 - cx) * (w - 1 - cx) + (h - 1 - cy) * (h - 1 - cy)});
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d r = camera.Unproject({static_cast<double>(u), static_cast<double>(v)});
      const size_t k = static_cast<size_t>(v) * w + u;
      rays_[k] = r.cast<float>();
      const double rr = ((u - cx) * (u - cx) + (v - cy) * (v - cy)) / r_corner2;
      vignette_[k] = static_cast<float>(1.0 - options.vignetting * rr * rr);
    }
  // A sub-pixel's footprint is 1/n of its pixel's.
  inv_f_ = (1.0 + options.blur_px) / (camera.fx() * options.supersample);
  bilinear_ = options.texture_filter == "bilinear";
}

// Ground footprint of a ray's pixel (or sub-pixel): its solid angle
// cos^3(theta)/f^2 at distance t/cos(theta) on ground tilted by i from the
// ray covers t^2 cos(theta) / (f^2 cos(i)); with dir = R (x', y', 1) that is
// (t/f)^2 / |dir_z| (ground taken as horizontal). Exactly t/f over a whole
// nadir view of flat ground, so a ground point keeps its blur as it crosses
// the image. The bilinear filter reads the finest level whatever the footprint.
double Renderer::Radiance(const Eigen::Vector3d& p, double t, const Eigen::Vector3d& dir) const {
  const double footprint = bilinear_ ? 0.0 : t * inv_f_ / std::sqrt(std::max(std::abs(dir.z()), 0.06));
  return world_.Appearance(p.x(), p.y(), footprint);
}

// The mean radiance of n x n rays on a regular grid over pixel (u, v). The
// sub-pixel rays step along the image's ray differentials (exact for a
// pinhole: (x', y', 1) is affine in (u, v); first order under distortion).
double Renderer::Supersampled(int u, int v, size_t k, const Eigen::Matrix3d& R, const Eigen::Vector3d& c, float z_lo,
                              float z_hi) const {
  const int w = camera_.width(), h = camera_.height(), n = options_.supersample;
  const Eigen::Vector3f du = u + 1 < w ? rays_[k + 1] - rays_[k] : rays_[k] - rays_[k - 1];
  const Eigen::Vector3f dv = v + 1 < h ? rays_[k + w] - rays_[k] : rays_[k] - rays_[k - w];
  const Raycaster& rc = world_.raycaster();
  double sum = 0;
  int hits = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const float ou = (i + 0.5f) / n - 0.5f, ov = (j + 0.5f) / n - 0.5f;
      const Eigen::Vector3d dir = R * (rays_[k] + ou * du + ov * dv).cast<double>();
      const auto t = rc.Intersect(c, dir, 1e-3, 1e7, z_hi, z_lo);
      if (!t) continue;
      sum += Radiance(c + *t * dir, *t, dir);
      ++hits;
    }
  return hits ? sum / hits : 0.0;
}

Renderer::Output Renderer::Render(const Rigid3d& world_from_cam, double time_s, uint64_t noise_seed) const {
  const int w = camera_.width(), h = camera_.height();
  Output out;
  const bool wide = options_.bit_depth == 16;
  out.image.create(h, w, wide ? CV_16UC1 : CV_8UC1);
  out.depth.create(h, w, CV_32FC1);
  const double gain = options_.gain * (1.0 + options_.exposure_drift *
                                                 std::sin(2 * M_PI * time_s / options_.exposure_period_s));
  const double full = wide ? 65535.0 : 255.0, scale = wide ? 257.0 : 1.0;
  const double noise_sigma = options_.noise_sigma * scale;
  const int n = options_.supersample;
  const double gamma = options_.gamma;
  const Eigen::Matrix3d& R = world_from_cam.R;
  const Eigen::Vector3d& c = world_from_cam.t;
  const Raycaster& rc = world_.raycaster();
  // Conservative terrain bounds per 16x16 tile. A tile's rays, while they
  // descend from z_hi to z_lo, stay above the xy box spanned by its corner
  // rays at those two heights (a pinhole maps the tile to a convex patch);
  // terrain inside that box bounds where they can hit. Starting from the
  // whole grid's range, two rounds shrink [z_lo, z_hi] to the local relief,
  // so rays start just above the ground and traverse only a few nodes.
  constexpr int kTile = 16;
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  const double margin = 2 * world_.heights().spacing;
  auto tile_bounds = [&](int tx, int ty, float* z_lo, float* z_hi) {
    *z_lo = rc.min_height();
    *z_hi = rc.max_height();
    const int u0 = tx * kTile, v0 = ty * kTile;
    const int u1 = std::min(u0 + kTile, w) - 1, v1 = std::min(v0 + kTile, h) - 1;
    const int us[4] = {u0, u1, u0, u1}, vs[4] = {v0, v0, v1, v1};
    Eigen::Vector3d dirs[4];
    for (int k = 0; k < 4; ++k) {
      dirs[k] = R * rays_[static_cast<size_t>(vs[k]) * w + us[k]].cast<double>();
      if (dirs[k].z() >= -1e-6) return;  // a ray that never descends: keep the global range
    }
    for (int round = 0; round < 2; ++round) {
      if (c.z() <= *z_hi) return;  // camera within the relief: no useful bound
      double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
      for (const Eigen::Vector3d& d : dirs)
        for (double z : {static_cast<double>(*z_hi), static_cast<double>(*z_lo)}) {
          const double t = (z - c.z()) / d.z();
          x0 = std::min(x0, c.x() + t * d.x());
          x1 = std::max(x1, c.x() + t * d.x());
          y0 = std::min(y0, c.y() + t * d.y());
          y1 = std::max(y1, c.y() + t * d.y());
        }
      const double m = margin + 0.02 * std::max(x1 - x0, y1 - y0);
      std::tie(*z_lo, *z_hi) = rc.MinMaxInRect(x0 - m, y0 - m, x1 + m, y1 + m);
    }
  };
  const float* table = GaussianTable().data();
  std::vector<int> missed(tiles_y, 0);
  ParallelFor(0, tiles_y, ResolveThreads(options_.threads), [&](int ty) {
    for (int tx = 0; tx < tiles_x; ++tx) {
      float z_lo, z_hi;
      tile_bounds(tx, ty, &z_lo, &z_hi);
      for (int v = ty * kTile; v < std::min((ty + 1) * kTile, h); ++v) {
        float* depth_row = out.depth.ptr<float>(v);
        for (int u = tx * kTile; u < std::min((tx + 1) * kTile, w); ++u) {
          const size_t k = static_cast<size_t>(v) * w + u;
          const Eigen::Vector3d dir = R * rays_[k].cast<double>();
          const auto t = rc.Intersect(c, dir, 1e-3, 1e7, z_hi, z_lo);
          double value = 0;
          if (t) {
            depth_row[u] = static_cast<float>(*t);
            value = n == 1 ? Radiance(c + *t * dir, *t, dir) : Supersampled(u, v, k, R, c, z_lo, z_hi);
            value = full * gain * vignette_[k] * value;
          } else {
            depth_row[u] = std::numeric_limits<float>::quiet_NaN();
            ++missed[ty];
          }
          if (gamma != 1.0) value = full * std::pow(std::clamp(value / full, 0.0, 1.0), 1.0 / gamma);
          // Noise from a hash of (seed, pixel): independent of tile order and threads.
          if (noise_sigma > 0) value += noise_sigma * table[Hash64(noise_seed * 0x9e3779b97f4a7c15ull + k) >> 48];
          value = std::clamp(std::round(value), 0.0, full);
          if (wide) out.image.ptr<uint16_t>(v)[u] = static_cast<uint16_t>(value);
          else out.image.ptr<uint8_t>(v)[u] = static_cast<uint8_t>(value);
        }
      }
    }
  });
  for (int m : missed) out.missed_pixels += m;
  return out;
}

}  // namespace touchdown::sim
