#include "sim/renderer.h"

#include <cmath>
#include <limits>
#include <random>
#include <sstream>

#include "modules/common/parallel.h"
#include "sim/noise.h"

namespace touchdown::sim {

Status ImageOptions::Validate() const {
  std::ostringstream e;
  if (!(noise_sigma >= 0 && noise_sigma <= 100)) e << "image.noise_sigma must be in [0, 100], got " << noise_sigma;
  else if (!(exposure_drift >= 0 && exposure_drift <= 0.5)) e << "image.exposure_drift must be in [0, 0.5], got " << exposure_drift;
  else if (!(exposure_period_s > 0)) e << "image.exposure_period_s must be > 0, got " << exposure_period_s;
  else if (!(vignetting >= 0 && vignetting <= 0.9)) e << "image.vignetting must be in [0, 0.9], got " << vignetting;
  else if (!(gain > 0 && gain <= 10)) e << "image.gain must be in (0, 10], got " << gain;
  else if (bit_depth != 8 && bit_depth != 16) e << "image.bit_depth must be 8 or 16, got " << bit_depth;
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
  const double inv_f = 1.0 / camera_.fx();
  const Eigen::Matrix3d& R = world_from_cam.R;
  const Eigen::Vector3d& c = world_from_cam.t;
  const Raycaster& rc = world_.raycaster();
  std::vector<int> missed(h, 0);
  ParallelFor(0, h, ResolveThreads(options_.threads), [&](int v) {
    std::mt19937_64 rng(Hash64(noise_seed * 1000003 + static_cast<uint64_t>(v)));
    std::normal_distribution<double> noise(0.0, options_.noise_sigma);
    float* depth_row = out.depth.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      const size_t k = static_cast<size_t>(v) * w + u;
      const Eigen::Vector3d dir = R * rays_[k].cast<double>();
      const auto t = rc.Intersect(c, dir, 1e-3, 1e7);
      double value = 0;
      if (t) {
        depth_row[u] = static_cast<float>(*t);
        const Eigen::Vector3d p = c + *t * dir;
        // Ground footprint of the pixel: depth/f along the ray, stretched by
        // the obliquity of the ray w.r.t. the vertical.
        const double norm = dir.norm();
        const double obliquity = std::max(std::abs(dir.z()) / norm, 0.25);
        const double footprint = *t * inv_f * norm / obliquity;
        value = full * gain * vignette_[k] * world_.Appearance(p.x(), p.y(), footprint);
      } else {
        depth_row[u] = std::numeric_limits<float>::quiet_NaN();
        ++missed[v];
      }
      if (options_.noise_sigma > 0) value += scale * noise(rng);
      value = std::clamp(std::round(value), 0.0, full);
      if (wide) out.image.ptr<uint16_t>(v)[u] = static_cast<uint16_t>(value);
      else out.image.ptr<uint8_t>(v)[u] = static_cast<uint8_t>(value);
    }
  });
  for (int m : missed) out.missed_pixels += m;
  return out;
}

}  // namespace touchdown::sim
