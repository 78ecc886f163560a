#include "sim/safe_mask.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "modules/common/parallel.h"

namespace touchdown::sim {

Status SafeMaskOptions::Validate() const {
  std::ostringstream e;
  if (!(site_radius_m > 0 && site_radius_m <= 100)) e << "safe_mask.site_radius_m must be in (0, 100], got " << site_radius_m;
  else if (!(max_slope_deg > 0 && max_slope_deg < 90)) e << "safe_mask.max_slope_deg must be in (0, 90), got " << max_slope_deg;
  else if (!(max_rms_m > 0)) e << "safe_mask.max_rms_m must be > 0, got " << max_rms_m;
  else if (!(max_obstacle_m > 0)) e << "safe_mask.max_obstacle_m must be > 0, got " << max_obstacle_m;
  else if (!(resolution_m > 0 && resolution_m <= 100)) e << "safe_mask.resolution_m must be in (0, 100], got " << resolution_m;
  else if (threads < 0 || threads > 256) e << "safe_mask.threads must be in [0, 256], got " << threads;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

namespace {
// Moments of (X, Y, Z) relative to the disc centre and a reference height.
struct Moments {
  double n = 0, x = 0, y = 0, z = 0, xx = 0, xy = 0, yy = 0, xz = 0, yz = 0, zz = 0;
};

struct PlaneFit {
  double a = 0, b = 0, c = 0, slope_deg = 90, rms = 1e9;
  bool ok = false;
};

PlaneFit FitPlane(const Moments& m) {
  PlaneFit f;
  if (m.n < 3) return f;
  Eigen::Matrix3d A;
  A << m.xx, m.xy, m.x, m.xy, m.yy, m.y, m.x, m.y, m.n;
  const Eigen::Vector3d rhs(m.xz, m.yz, m.z);
  const Eigen::Vector3d s = A.ldlt().solve(rhs);
  if (!s.allFinite()) return f;
  f.a = s.x();
  f.b = s.y();
  f.c = s.z();
  const double sse = std::max(0.0, m.zz - s.dot(rhs));
  f.rms = std::sqrt(sse / m.n);
  f.slope_deg = std::atan(std::hypot(f.a, f.b)) * 180.0 / M_PI;
  f.ok = true;
  return f;
}
}  // namespace

SiteStats EvaluateSite(const HeightGrid& h, double cx, double cy, double radius) {
  Moments m;
  const double zref = h.Bilinear(std::clamp(cx, h.x0, h.x_max()), std::clamp(cy, h.y0, h.y_max()));
  const int i0 = std::max(0, static_cast<int>(std::ceil((cx - radius - h.x0) / h.spacing)));
  const int i1 = std::min(h.nx - 1, static_cast<int>(std::floor((cx + radius - h.x0) / h.spacing)));
  const int j0 = std::max(0, static_cast<int>(std::ceil((cy - radius - h.y0) / h.spacing)));
  const int j1 = std::min(h.ny - 1, static_cast<int>(std::floor((cy + radius - h.y0) / h.spacing)));
  for (int j = j0; j <= j1; ++j)
    for (int i = i0; i <= i1; ++i) {
      const double X = h.x(i) - cx, Y = h.y(j) - cy;
      if (X * X + Y * Y > radius * radius) continue;
      const double Z = h.at(i, j) - zref;
      m.n += 1; m.x += X; m.y += Y; m.z += Z;
      m.xx += X * X; m.xy += X * Y; m.yy += Y * Y; m.xz += X * Z; m.yz += Y * Z; m.zz += Z * Z;
    }
  const PlaneFit f = FitPlane(m);
  double max_res = -1e300;
  for (int j = j0; j <= j1; ++j)
    for (int i = i0; i <= i1; ++i) {
      const double X = h.x(i) - cx, Y = h.y(j) - cy;
      if (X * X + Y * Y > radius * radius) continue;
      max_res = std::max(max_res, h.at(i, j) - zref - (f.a * X + f.b * Y + f.c));
    }
  return {f.slope_deg, f.rms, max_res, static_cast<int>(m.n)};
}

Grid<uint8_t> ComputeSafeMask(const HeightGrid& h, const SafeMaskOptions& o) {
  const double res = o.resolution_m, R = o.site_radius_m;
  const int mx = static_cast<int>(std::floor((h.x_max() - h.x0) / res + 1e-9)) + 1;
  const int my = static_cast<int>(std::floor((h.y_max() - h.y0) / res + 1e-9)) + 1;
  Grid<uint8_t> mask(mx, my, h.x0, h.y0, res, 0);
  const int rp = static_cast<int>(std::floor(R / h.spacing));  // disc radius in posts
  // Half-width of the disc's span in posts for each row offset.
  std::vector<int> half(2 * rp + 1);
  for (int d = -rp; d <= rp; ++d) half[d + rp] = static_cast<int>(std::floor(std::sqrt(std::max(0.0, R * R - (d * h.spacing) * (d * h.spacing))) / h.spacing + 1e-9));

  ParallelFor(0, my, ResolveThreads(o.threads), [&](int mj) {
    const double cy = mask.y(mj);
    if (cy - R < h.y0 || cy + R > h.y_max()) return;
    const int cj = static_cast<int>(std::lround((cy - h.y0) / h.spacing));
    // Row prefix sums (of x, x^2, z, xz, z^2, relative to the row start and a
    // reference height) for the 2*rp+1 post rows this mask row needs.
    const int rows = 2 * rp + 1;
    std::vector<double> px(static_cast<size_t>(rows) * (h.nx + 1)), pxx(px.size()), pz(px.size()), pxz(px.size()), pzz(px.size());
    const double zref = h.at(h.nx / 2, std::clamp(cj, 0, h.ny - 1));
    for (int r = 0; r < rows; ++r) {
      const int j = std::clamp(cj - rp + r, 0, h.ny - 1);
      const size_t base = static_cast<size_t>(r) * (h.nx + 1);
      px[base] = pxx[base] = pz[base] = pxz[base] = pzz[base] = 0;
      for (int i = 0; i < h.nx; ++i) {
        const double x = i * h.spacing, z = h.at(i, j) - zref;
        px[base + i + 1] = px[base + i] + x;
        pxx[base + i + 1] = pxx[base + i] + x * x;
        pz[base + i + 1] = pz[base + i] + z;
        pxz[base + i + 1] = pxz[base + i] + x * z;
        pzz[base + i + 1] = pzz[base + i] + z * z;
      }
    }
    for (int mi = 0; mi < mx; ++mi) {
      const double cx = mask.x(mi);
      if (cx - R < h.x0 || cx + R > h.x_max()) continue;
      const int ci = static_cast<int>(std::lround((cx - h.x0) / h.spacing));
      const double ccx = ci * h.spacing;  // centre in row-relative coordinates
      const double ccy = h.y(cj);
      Moments m;
      for (int r = 0; r < rows; ++r) {
        const int a = ci - half[r], b = ci + half[r] + 1;
        if (a < 0 || b > h.nx) continue;
        const size_t base = static_cast<size_t>(r) * (h.nx + 1);
        const double n = b - a, sx = px[base + b] - px[base + a], sxx = pxx[base + b] - pxx[base + a];
        const double sz = pz[base + b] - pz[base + a], sxz = pxz[base + b] - pxz[base + a], szz = pzz[base + b] - pzz[base + a];
        const double Y = h.y(std::clamp(cj - rp + r, 0, h.ny - 1)) - ccy;
        const double SX = sx - n * ccx, SXX = sxx - 2 * ccx * sx + n * ccx * ccx, SXZ = sxz - ccx * sz;
        m.n += n; m.x += SX; m.y += n * Y; m.z += sz;
        m.xx += SXX; m.xy += Y * SX; m.yy += n * Y * Y; m.xz += SXZ; m.yz += Y * sz; m.zz += szz;
      }
      const PlaneFit f = FitPlane(m);
      if (!f.ok || f.slope_deg > o.max_slope_deg || f.rms > o.max_rms_m) continue;
      // Obstacle test on the survivors only: the maximum residual needs every post.
      bool clear = true;
      for (int r = 0; r < rows && clear; ++r) {
        const int j = cj - rp + r;
        const double Y = h.y(j) - ccy;
        const double base_z = f.b * Y + f.c + zref;
        for (int i = ci - half[r]; i <= ci + half[r]; ++i) {
          if (h.at(i, j) - (base_z + f.a * (i - ci) * h.spacing) > o.max_obstacle_m) {
            clear = false;
            break;
          }
        }
      }
      mask.at(mi, mj) = clear ? 1 : 0;
    }
  });
  return mask;
}

}  // namespace touchdown::sim
