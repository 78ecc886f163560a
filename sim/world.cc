#include "sim/world.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include "modules/common/parallel.h"
#include "sim/georaster.h"
#include "sim/noise.h"
#include "modules/common/pose.h"

namespace touchdown::sim {
namespace {


template <typename T>
std::string Str(const T& v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

Status Check(bool ok, const std::string& field, const std::string& constraint, double value) {
  return ok ? Status::Ok() : Status::Error(field + " must be " + constraint + ", got " + Str(value));
}

double SmoothStep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// ---------------------------------------------------------------- terrain

struct Ramp {
  double x, y, half, yaw, grade_rad, z, gx, gy;  // plane z + gx*(x-x0) + gy*(y-y0)
};

double NaturalRelief(const ProceduralTerrainOptions& p, double x, double y, uint64_t seed) {
  const double hills = p.relief_m * Fbm(x / p.hill_wavelength_m, y / p.hill_wavelength_m, 5, 0.5, seed);
  const double ridges =
      p.ridge_height_m * (RidgedFbm(x / p.ridge_wavelength_m + 7.3, y / p.ridge_wavelength_m - 2.1, 3, seed + 17) - 0.5);
  const double rough = p.roughness_m * Fbm(x / p.roughness_wavelength_m + 3.1, y / p.roughness_wavelength_m - 5.7, 2, 0.5, seed + 29);
  return hills + ridges + rough;
}

// Coarse procedural height grid covering [x0, x1] x [y0, y1] plus plateaus.
HeightGrid BuildProceduralCoarse(const WorldOptions& o, double x0, double y0, double x1, double y1,
                                 std::vector<Plateau>* plateaus, int threads) {
  const ProceduralTerrainOptions& p = o.procedural;
  const double cs = p.coarse_spacing_m;
  const int nx = static_cast<int>(std::ceil((x1 - x0) / cs)) + 1;
  const int ny = static_cast<int>(std::ceil((y1 - y0) / cs)) + 1;
  HeightGrid g(nx, ny, x0, y0, cs);
  const uint64_t seed = Hash64(o.seed * 31 + 1);

  // Features keep apart from each other and from the world's edge.
  std::mt19937_64 rng(Hash64(o.seed * 31 + 2));
  const double margin = 20 + p.plateau_radius_max_m * 1.8;
  const double wx0 = -0.5 * o.size_east_m + margin, wx1 = 0.5 * o.size_east_m - margin;
  const double wy0 = -0.5 * o.size_north_m + margin, wy1 = 0.5 * o.size_north_m - margin;
  std::uniform_real_distribution<double> ux(std::min(wx0, 0.0), std::max(wx1, 0.0)),
      uy(std::min(wy0, 0.0), std::max(wy1, 0.0)), u01(0, 1);
  struct Disc { double x, y, r; };
  std::vector<Disc> taken;
  auto place = [&](double r, double* x, double* y) {
    for (int attempt = 0; attempt < 200; ++attempt) {
      *x = ux(rng);
      *y = uy(rng);
      bool ok = true;
      for (const Disc& d : taken) ok &= std::hypot(*x - d.x, *y - d.y) > r + d.r + 10;
      if (o.target.enabled) ok &= std::hypot(*x - o.target.east_m, *y - o.target.north_m) > r + 10;
      if (ok) {
        taken.push_back({*x, *y, r});
        return true;
      }
    }
    return false;
  };
  // A flat plateau under the landing target, so the target marks a safe site.
  if (o.target.enabled) {
    const double r = std::max(p.plateau_radius_min_m,
                              0.75 * std::hypot(o.target.squares_x, o.target.squares_y) * o.target.square_m + 8);
    plateaus->push_back({o.target.east_m, o.target.north_m, r, 0, true});
    taken.push_back({o.target.east_m, o.target.north_m, r * 1.8});
  }
  for (int k = 0; k < p.plateaus; ++k) {
    const double r = p.plateau_radius_min_m + u01(rng) * (p.plateau_radius_max_m - p.plateau_radius_min_m);
    double x, y;
    if (place(r * 1.8, &x, &y)) plateaus->push_back({x, y, r, 0, k % 2 == 0});
  }
  static constexpr double kGrades[] = {1, 2, 3, 5, 8, 12, 18, 25, 35};
  std::vector<Ramp> ramps;
  for (int k = 0; k < p.ramps; ++k) {
    const double half = 0.5 * p.ramp_size_m;
    double x, y;
    if (!place(half * 2.2, &x, &y)) continue;
    const double yaw = u01(rng) * 2 * M_PI, grade = kGrades[k % 9] * kRadPerDeg;
    ramps.push_back({x, y, half, yaw, grade, 0, std::tan(grade) * std::cos(yaw), std::tan(grade) * std::sin(yaw)});
  }
  for (Plateau& pl : *plateaus) pl.z = NaturalRelief(p, pl.x, pl.y, seed);
  for (Ramp& r : ramps) r.z = NaturalRelief(p, r.x, r.y, seed);

  ParallelFor(0, ny, threads, [&](int j) {
    for (int i = 0; i < nx; ++i) {
      const double x = g.x(i), y = g.y(j);
      double z = NaturalRelief(p, x, y, seed);
      for (const Ramp& r : ramps) {
        // Square patch rotated by yaw; blend over 0.6 * half outside it.
        const double dx = x - r.x, dy = y - r.y;
        const double lx = std::abs(std::cos(r.yaw) * dx + std::sin(r.yaw) * dy);
        const double ly = std::abs(-std::sin(r.yaw) * dx + std::cos(r.yaw) * dy);
        const double d = std::max(lx, ly);
        if (d < r.half * 1.6) {
          const double w = 1 - SmoothStep(r.half, r.half * 1.6, d);
          z = w * (r.z + r.gx * dx + r.gy * dy) + (1 - w) * z;
        }
      }
      for (const Plateau& pl : *plateaus) {
        const double d = std::hypot(x - pl.x, y - pl.y);
        if (d < pl.radius * 1.8) {
          const double w = 1 - SmoothStep(pl.radius, pl.radius * 1.8, d);
          z = w * pl.z + (1 - w) * z;
        }
      }
      g.at(i, j) = static_cast<float>(z);
    }
  });
  return g;
}

// Coarse ENU height grid sampled from a DEM: z = h_dem - h_ref where h_ref
// is the ellipsoid height of the ENU point (x, y, 0) (DESIGN §3: DEM heights
// are taken as ellipsoid heights).
StatusOr<HeightGrid> BuildDemCoarse(const WorldOptions& o, const LocalFrame& frame, double x0, double y0,
                                    double x1, double y1) {
  auto raster_or = GeoRaster::Open(o.dem_path);
  if (!raster_or.ok()) return raster_or.status();
  GeoRaster& dem = *raster_or;
  // Coarse spacing: half the DEM's post spacing in metres, clamped.
  const double post_m = dem.info().geographic ? dem.info().pixel_size_y * 111320.0 : dem.info().pixel_size_y;
  const double cs = std::clamp(0.5 * post_m, 2.0, 50.0);
  const int nx = static_cast<int>(std::ceil((x1 - x0) / cs)) + 1;
  const int ny = static_cast<int>(std::ceil((y1 - y0) / cs)) + 1;
  HeightGrid g(nx, ny, x0, y0, cs);
  // Pixel coordinates of every coarse sample; the window to load covers them.
  std::vector<Eigen::Vector2d> px(static_cast<size_t>(nx) * ny);
  std::vector<double> href(px.size());
  double cmin = 1e300, cmax = -1e300, rmin = 1e300, rmax = -1e300;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const Geodetic geo = frame.ToGeodetic({g.x(i), g.y(j), 0});
      const auto p = dem.PixelOf(geo.lat_deg, geo.lon_deg);
      if (!p) return Status::Error(o.dem_path + ": cannot transform (" + Str(geo.lat_deg) + ", " + Str(geo.lon_deg) + ") into the DEM's CRS");
      const size_t k = static_cast<size_t>(j) * nx + i;
      px[k] = *p;
      href[k] = geo.height_m;
      if (p->x() < 1 || p->y() < 1 || p->x() > dem.info().width - 2 || p->y() > dem.info().height - 2) {
        return Status::Error(o.dem_path + ": DEM does not cover the world at lat " + Str(geo.lat_deg) +
                             ", lon " + Str(geo.lon_deg) + " (world " + Str(o.size_east_m) + " x " +
                             Str(o.size_north_m) + " m around the origin)");
      }
      cmin = std::min(cmin, p->x());
      cmax = std::max(cmax, p->x());
      rmin = std::min(rmin, p->y());
      rmax = std::max(rmax, p->y());
    }
  }
  const int c0 = static_cast<int>(std::floor(cmin)) - 2, r0 = static_cast<int>(std::floor(rmin)) - 2;
  TD_RETURN_IF_ERROR(dem.LoadWindow(c0, r0, static_cast<int>(std::ceil(cmax)) + 3 - c0,
                                    static_cast<int>(std::ceil(rmax)) + 3 - r0));
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const size_t k = static_cast<size_t>(j) * nx + i;
      const auto h = dem.SampleBicubic(px[k].x(), px[k].y());
      if (!h) {
        const Geodetic geo = frame.ToGeodetic({g.x(i), g.y(j), 0});
        return Status::Error(o.dem_path + ": nodata under the world at lat " + Str(geo.lat_deg) + ", lon " +
                             Str(geo.lon_deg) + " (pixel " + Str(std::round(px[k].x())) + ", " +
                             Str(std::round(px[k].y())) + ")");
      }
      g.values[k] = static_cast<float>(*h - href[k]);
    }
  }
  return g;
}

// ---------------------------------------------------------------- obstacles

void PlaceObstacles(const WorldOptions& o, const HeightGrid& h, const std::vector<Plateau>& plateaus,
                    std::vector<Obstacle>* out) {
  std::mt19937_64 rng(Hash64(o.seed * 31 + 3));
  std::uniform_real_distribution<double> u01(0, 1);
  const double edge = 10;
  auto random_xy = [&](double* x, double* y) {
    *x = h.x0 + edge + u01(rng) * (h.x_max() - h.x0 - 2 * edge);
    *y = h.y0 + edge + u01(rng) * (h.y_max() - h.y0 - 2 * edge);
  };
  auto allowed = [&](double x, double y, double r) {
    if (o.target.enabled && std::hypot(x - o.target.east_m, y - o.target.north_m) < o.obstacles.target_clear_radius_m + r) return false;
    for (const Plateau& p : plateaus)
      if (p.clear && std::hypot(x - p.x, y - p.y) < p.radius * 1.8 + r + 3) return false;
    return true;
  };
  auto add = [&](Obstacle::Kind kind, double x, double y, double hl, double hw, double yaw, double height) {
    // Base: the lowest ground under the footprint, so roofs are level.
    double base = 1e300;
    for (double a : {-1.0, 0.0, 1.0})
      for (double b : {-1.0, 0.0, 1.0}) {
        const double px = std::clamp(x + a * hl, h.x0, h.x_max()), py = std::clamp(y + b * hl, h.y0, h.y_max());
        base = std::min(base, h.Bilinear(px, py));
      }
    if (kind == Obstacle::Kind::kRock) base = h.Bilinear(x, y);
    out->push_back({kind, x, y, hl, hw, yaw, height, base});
  };
  for (int k = 0; k < o.obstacles.buildings; ++k) {
    for (int attempt = 0; attempt < 50; ++attempt) {
      double x, y;
      random_xy(&x, &y);
      const double hl = 3 + 7 * u01(rng), hw = 3 + 5 * u01(rng);
      if (!allowed(x, y, std::hypot(hl, hw))) continue;
      add(Obstacle::Kind::kBuilding, x, y, hl, hw, u01(rng) * M_PI, 3 + 7 * u01(rng));
      break;
    }
  }
  for (int k = 0; k < o.obstacles.trees; ++k) {
    for (int attempt = 0; attempt < 50; ++attempt) {
      double x, y;
      random_xy(&x, &y);
      const double r = 1.5 + 2.5 * u01(rng);
      if (!allowed(x, y, r)) continue;
      // Cones (yaw = 0) and cylinders (yaw = 1) in turn.
      add(Obstacle::Kind::kTree, x, y, r, r, k % 3 == 0 ? 1.0 : 0.0, 4 + 8 * u01(rng));
      break;
    }
  }
  auto add_rock = [&](double x, double y) {
    const double height = 0.2 + 0.8 * u01(rng);
    add(Obstacle::Kind::kRock, x, y, height * (1.2 + 0.8 * u01(rng)), 0, 0, height);
  };
  for (int k = 0; k < o.obstacles.rocks; ++k) {
    for (int attempt = 0; attempt < 50; ++attempt) {
      double x, y;
      random_xy(&x, &y);
      if (!allowed(x, y, 1.5)) continue;
      add_rock(x, y);
      break;
    }
  }
  for (const Plateau& p : plateaus) {
    if (p.clear) continue;
    for (int k = 0; k < o.obstacles.rocks_per_rough_plateau; ++k) {
      const double a = u01(rng) * 2 * M_PI, r = std::sqrt(u01(rng)) * p.radius * 0.8;
      add_rock(p.x + r * std::cos(a), p.y + r * std::sin(a));
    }
  }
}

// Raises `h` to each obstacle's surface; returns per-post obstacle ids (0 = none).
std::vector<int32_t> StampObstacles(const std::vector<Obstacle>& obstacles, HeightGrid* h) {
  std::vector<int32_t> id(h->values.size(), 0);
  for (size_t k = 0; k < obstacles.size(); ++k) {
    const Obstacle& ob = obstacles[k];
    const double reach = std::hypot(ob.half_length, ob.half_width) + h->spacing;
    const int i0 = std::max(0, static_cast<int>(std::floor((ob.x - reach - h->x0) / h->spacing)));
    const int i1 = std::min(h->nx - 1, static_cast<int>(std::ceil((ob.x + reach - h->x0) / h->spacing)));
    const int j0 = std::max(0, static_cast<int>(std::floor((ob.y - reach - h->y0) / h->spacing)));
    const int j1 = std::min(h->ny - 1, static_cast<int>(std::ceil((ob.y + reach - h->y0) / h->spacing)));
    const double c = std::cos(ob.yaw), s = std::sin(ob.yaw);
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const double dx = h->x(i) - ob.x, dy = h->y(j) - ob.y;
        double top = -1e300;
        switch (ob.kind) {
          case Obstacle::Kind::kBuilding: {
            const double lx = c * dx + s * dy, ly = -s * dx + c * dy;
            if (std::abs(lx) <= ob.half_length && std::abs(ly) <= ob.half_width) top = ob.base_z + ob.height;
            break;
          }
          case Obstacle::Kind::kTree: {
            const double r = std::hypot(dx, dy) / ob.half_length;
            if (r <= 1) top = ob.base_z + ob.height * (ob.yaw > 0.5 ? 1.0 : 1.0 - 0.85 * r);
            break;
          }
          case Obstacle::Kind::kRock: {
            const double r = std::hypot(dx, dy) / ob.half_length;
            if (r < 1) top = ob.base_z + ob.height * std::sqrt(1 - r * r);
            break;
          }
        }
        float& z = h->at(i, j);
        if (top > z) {
          z = static_cast<float>(top);
          id[static_cast<size_t>(j) * h->nx + i] = static_cast<int32_t>(k + 1);
        }
      }
    }
  }
  return id;
}

// ---------------------------------------------------------------- appearance

struct Road {
  double px, py, dx, dy, width, meander_amp, meander_len;
};

float ProceduralAlbedo(const WorldOptions& o, const std::vector<Road>& roads, double x, double y,
                       double slope, uint64_t seed) {
  const AppearanceOptions& a = o.appearance;
  // Fields: jittered-grid Voronoi cells, each with its own albedo and pattern.
  const double fs = a.field_size_m;
  const double gx = x / fs, gy = y / fs;
  const int64_t ci = static_cast<int64_t>(std::floor(gx)), cj = static_cast<int64_t>(std::floor(gy));
  double best = 1e300;
  int64_t bi = 0, bj = 0;
  for (int64_t j = cj - 1; j <= cj + 1; ++j)
    for (int64_t i = ci - 1; i <= ci + 1; ++i) {
      const double fx = i + HashUniform(i, j, seed), fy = j + HashUniform(i, j, seed + 1);
      const double d = (fx - gx) * (fx - gx) + (fy - gy) * (fy - gy);
      if (d < best) {
        best = d;
        bi = i;
        bj = j;
      }
    }
  double albedo = 0.25 + 0.35 * HashUniform(bi, bj, seed + 2);
  const double kind = HashUniform(bi, bj, seed + 3);
  if (kind < 0.35) {  // crop rows
    const double th = HashUniform(bi, bj, seed + 4) * M_PI, period = 2 + 3 * HashUniform(bi, bj, seed + 5);
    albedo += 0.08 * std::sin(2 * M_PI * (x * std::cos(th) + y * std::sin(th)) / period);
  }
  // Multi-scale detail so direct methods have texture at every pixel scale.
  albedo += a.detail_contrast * Fbm(x / 6.0, y / 6.0, 5, 0.65, seed + 6);
  albedo += 0.10 * Fbm(x / 45.0, y / 45.0, 3, 0.5, seed + 7);
  // Steep ground is bare rock: greyer with more contrast.
  const double rock = SmoothStep(0.35, 0.7, slope);
  albedo = (1 - rock) * albedo + rock * (0.48 + 1.5 * a.detail_contrast * Fbm(x / 3.0, y / 3.0, 4, 0.6, seed + 8));
  for (const Road& r : roads) {
    const double rx = x - r.px, ry = y - r.py;
    const double along = rx * r.dx + ry * r.dy, across = -rx * r.dy + ry * r.dx;
    const double d = std::abs(across - r.meander_amp * std::sin(along / r.meander_len));
    if (d < r.width * 0.5 + 0.5) {
      const double w = 1 - SmoothStep(r.width * 0.5 - 0.5, r.width * 0.5 + 0.5, d);
      const double road = 0.62 + 0.06 * Fbm(x / 2.0, y / 2.0, 3, 0.5, seed + 9);
      albedo = w * road + (1 - w) * albedo;
    }
  }
  return static_cast<float>(albedo);
}

float ObstacleAlbedo(const Obstacle& ob, size_t index, double x, double y, uint64_t seed) {
  const double n = Fbm(x / 1.5, y / 1.5, 3, 0.6, seed + 11);
  switch (ob.kind) {
    case Obstacle::Kind::kBuilding:
      return static_cast<float>(0.35 + 0.45 * HashUniform(static_cast<int64_t>(index), 1, seed) + 0.05 * n);
    case Obstacle::Kind::kTree:
      return static_cast<float>(0.16 + 0.08 * HashUniform(static_cast<int64_t>(index), 2, seed) + 0.08 * n);
    case Obstacle::Kind::kRock:
      return static_cast<float>(0.55 + 0.08 * n);
  }
  return 0.5f;
}

// Checkerboard coverage of texel (x, y): returns albedo to paint and the
// weight of the board over the texel (4x4 supersampling, so edges are anti-aliased).
bool TargetAlbedo(const TargetOptions& t, double x, double y, double texel, float* albedo, float* weight) {
  const double c = std::cos(t.yaw_deg * kRadPerDeg), s = std::sin(t.yaw_deg * kRadPerDeg);
  const double w = t.squares_x * t.square_m, h = t.squares_y * t.square_m;
  int inside = 0, white = 0;
  for (int b = 0; b < 4; ++b)
    for (int a = 0; a < 4; ++a) {
      const double sx = x + (a - 1.5) * texel / 4, sy = y + (b - 1.5) * texel / 4;
      const double dx = sx - t.east_m, dy = sy - t.north_m;
      const double lx = c * dx + s * dy + 0.5 * w, ly = -s * dx + c * dy + 0.5 * h;
      if (lx < 0 || ly < 0 || lx >= w || ly >= h) continue;
      ++inside;
      const int qi = static_cast<int>(lx / t.square_m), qj = static_cast<int>(ly / t.square_m);
      white += (qi + qj) % 2;
    }
  if (inside == 0) return false;
  *weight = inside / 16.0f;
  *albedo = static_cast<float>((0.06 * (inside - white) + 0.92 * white) / inside);
  return true;
}

}  // namespace

Status ProceduralTerrainOptions::Validate() const {
  TD_RETURN_IF_ERROR(Check(relief_m >= 0 && relief_m <= 2000, "terrain.procedural.relief_m", "in [0, 2000]", relief_m));
  TD_RETURN_IF_ERROR(Check(hill_wavelength_m >= 10, "terrain.procedural.hill_wavelength_m", ">= 10", hill_wavelength_m));
  TD_RETURN_IF_ERROR(Check(ridge_height_m >= 0 && ridge_height_m <= 2000, "terrain.procedural.ridge_height_m", "in [0, 2000]", ridge_height_m));
  TD_RETURN_IF_ERROR(Check(ridge_wavelength_m >= 10, "terrain.procedural.ridge_wavelength_m", ">= 10", ridge_wavelength_m));
  TD_RETURN_IF_ERROR(Check(roughness_m >= 0 && roughness_m <= 100, "terrain.procedural.roughness_m", "in [0, 100]", roughness_m));
  TD_RETURN_IF_ERROR(Check(roughness_wavelength_m >= 2 * coarse_spacing_m, "terrain.procedural.roughness_wavelength_m", ">= 2 * coarse_spacing_m", roughness_wavelength_m));
  TD_RETURN_IF_ERROR(Check(plateaus >= 0 && plateaus <= 1000, "terrain.procedural.plateaus", "in [0, 1000]", plateaus));
  TD_RETURN_IF_ERROR(Check(plateau_radius_min_m >= 3, "terrain.procedural.plateau_radius_min_m", ">= 3", plateau_radius_min_m));
  TD_RETURN_IF_ERROR(Check(plateau_radius_max_m >= plateau_radius_min_m, "terrain.procedural.plateau_radius_max_m", ">= plateau_radius_min_m", plateau_radius_max_m));
  TD_RETURN_IF_ERROR(Check(ramps >= 0 && ramps <= 1000, "terrain.procedural.ramps", "in [0, 1000]", ramps));
  TD_RETURN_IF_ERROR(Check(ramp_size_m >= 5, "terrain.procedural.ramp_size_m", ">= 5", ramp_size_m));
  return Check(coarse_spacing_m >= 0.5 && coarse_spacing_m <= 50, "terrain.procedural.coarse_spacing_m", "in [0.5, 50]", coarse_spacing_m);
}

Status ObstacleOptions::Validate() const {
  TD_RETURN_IF_ERROR(Check(buildings >= 0 && buildings <= 100000, "obstacles.buildings", "in [0, 100000]", buildings));
  TD_RETURN_IF_ERROR(Check(trees >= 0 && trees <= 1000000, "obstacles.trees", "in [0, 1000000]", trees));
  TD_RETURN_IF_ERROR(Check(rocks >= 0 && rocks <= 1000000, "obstacles.rocks", "in [0, 1000000]", rocks));
  TD_RETURN_IF_ERROR(Check(rocks_per_rough_plateau >= 0 && rocks_per_rough_plateau <= 100, "obstacles.rocks_per_rough_plateau", "in [0, 100]", rocks_per_rough_plateau));
  return Check(target_clear_radius_m >= 0, "obstacles.target_clear_radius_m", ">= 0", target_clear_radius_m);
}

Status TargetOptions::Validate() const {
  if (!enabled) return Status::Ok();
  TD_RETURN_IF_ERROR(Check(squares_x >= 2 && squares_x <= 100, "target.squares[0]", "in [2, 100]", squares_x));
  TD_RETURN_IF_ERROR(Check(squares_y >= 2 && squares_y <= 100, "target.squares[1]", "in [2, 100]", squares_y));
  TD_RETURN_IF_ERROR(Check(square_m > 0.05 && square_m <= 20, "target.square_m", "in (0.05, 20]", square_m));
  TD_RETURN_IF_ERROR(Check(std::isfinite(east_m), "target.east_m", "finite", east_m));
  TD_RETURN_IF_ERROR(Check(std::isfinite(north_m), "target.north_m", "finite", north_m));
  return Check(std::isfinite(yaw_deg), "target.yaw_deg", "finite", yaw_deg);
}

Status AppearanceOptions::Validate() const {
  TD_RETURN_IF_ERROR(Check(roads >= 0 && roads <= 1000, "appearance.roads", "in [0, 1000]", roads));
  TD_RETURN_IF_ERROR(Check(field_size_m >= 5, "appearance.field_size_m", ">= 5", field_size_m));
  TD_RETURN_IF_ERROR(Check(detail_contrast >= 0 && detail_contrast <= 0.5, "appearance.detail_contrast", "in [0, 0.5]", detail_contrast));
  TD_RETURN_IF_ERROR(Check(std::isfinite(sun_azimuth_deg), "appearance.sun_azimuth_deg", "finite", sun_azimuth_deg));
  return Check(sun_elevation_deg > 0 && sun_elevation_deg <= 90, "appearance.sun_elevation_deg", "in (0, 90]", sun_elevation_deg);
}

Status WorldOptions::Validate() const {
  TD_RETURN_IF_ERROR(ValidateGeodetic(origin, "origin"));
  TD_RETURN_IF_ERROR(Check(resolution_m >= 0.02 && resolution_m <= 10, "terrain.resolution_m", "in [0.02, 10]", resolution_m));
  TD_RETURN_IF_ERROR(Check(size_east_m >= 20 * resolution_m && size_east_m <= 50000, "terrain.size_m[0]", "in [20 * resolution_m, 50000]", size_east_m));
  TD_RETURN_IF_ERROR(Check(size_north_m >= 20 * resolution_m && size_north_m <= 50000, "terrain.size_m[1]", "in [20 * resolution_m, 50000]", size_north_m));
  const double posts = (size_east_m / resolution_m) * (size_north_m / resolution_m);
  TD_RETURN_IF_ERROR(Check(posts <= 4.1e8, "terrain.size_m / terrain.resolution_m", "at most 4.1e8 posts (about 6.4 km^2 at 0.125 m)", posts));
  TD_RETURN_IF_ERROR(Check(micro_relief_m >= 0 && micro_relief_m <= 10, "terrain.micro_relief_m", "in [0, 10]", micro_relief_m));
  TD_RETURN_IF_ERROR(Check(micro_relief_wavelength_m >= 2 * resolution_m, "terrain.micro_relief_wavelength_m", ">= 2 * resolution_m", micro_relief_wavelength_m));
  if (dem_path.empty()) TD_RETURN_IF_ERROR(procedural.Validate());
  TD_RETURN_IF_ERROR(obstacles.Validate());
  TD_RETURN_IF_ERROR(appearance.Validate());
  TD_RETURN_IF_ERROR(target.Validate());
  if (target.enabled) {
    const double r = 0.5 * std::hypot(target.squares_x, target.squares_y) * target.square_m;
    if (std::abs(target.east_m) + r > 0.5 * size_east_m || std::abs(target.north_m) + r > 0.5 * size_north_m) {
      return Status::Error("target at (" + Str(target.east_m) + ", " + Str(target.north_m) + ") m is outside the world");
    }
  }
  return Check(threads >= 0 && threads <= 256, "threads", "in [0, 256]", threads);
}

std::vector<Grid<uint8_t>> BuildMips(Grid<uint8_t> base) {
  std::vector<Grid<uint8_t>> mips;
  mips.push_back(std::move(base));
  while (mips.back().nx > 2 && mips.back().ny > 2 && mips.size() < 16) {
    const Grid<uint8_t>& p = mips.back();
    Grid<uint8_t> n(p.nx / 2, p.ny / 2, p.x0 + 0.5 * p.spacing, p.y0 + 0.5 * p.spacing, 2 * p.spacing);
    for (int j = 0; j < n.ny; ++j)
      for (int i = 0; i < n.nx; ++i) {
        const int s = p.at(2 * i, 2 * j) + p.at(2 * i + 1, 2 * j) + p.at(2 * i, 2 * j + 1) + p.at(2 * i + 1, 2 * j + 1);
        n.at(i, j) = static_cast<uint8_t>((s + 2) / 4);
      }
    mips.push_back(std::move(n));
  }
  return mips;
}

float World::Appearance(double x, double y, double footprint_m) const {
  const double lod = std::log2(std::max(footprint_m / heights_.spacing, 1.0));
  const int l0 = std::min(static_cast<int>(lod), static_cast<int>(mips_.size()) - 1);
  const int l1 = std::min(l0 + 1, static_cast<int>(mips_.size()) - 1);
  const double f = std::clamp(lod - l0, 0.0, 1.0);
  auto sample = [&](const Grid<uint8_t>& g) {
    const double cx = std::clamp(x, g.x0, g.x_max()), cy = std::clamp(y, g.y0, g.y_max());
    return g.Bilinear(cx, cy);
  };
  const double a = sample(mips_[l0]);
  const double v = (f > 0 && l1 != l0) ? a + f * (sample(mips_[l1]) - a) : a;
  return static_cast<float>(v * (1.0 / 255.0));
}

std::unique_ptr<World> World::FromGrids(const Geodetic& origin, HeightGrid heights, Grid<uint8_t> appearance) {
  std::unique_ptr<World> w(new World());
  w->options_.origin = origin;
  w->frame_ = LocalFrame(origin);
  w->heights_ = std::move(heights);
  w->mips_ = BuildMips(std::move(appearance));
  w->raycaster_ = std::make_unique<Raycaster>(w->heights_);
  return w;
}

StatusOr<std::unique_ptr<World>> World::Build(const WorldOptions& o, const Progress& progress) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto say = [&](const std::string& s) {
    if (progress) progress(s);
  };
  const int threads = ResolveThreads(o.threads);
  std::unique_ptr<World> w(new World());
  w->options_ = o;
  w->frame_ = LocalFrame(o.origin);
  const double res = o.resolution_m;
  const double x0 = -0.5 * o.size_east_m, y0 = -0.5 * o.size_north_m;
  const double x1 = x0 + std::floor(o.size_east_m / res + 1e-9) * res;
  const double y1 = y0 + std::floor(o.size_north_m / res + 1e-9) * res;

  // 1. Large-scale relief on a coarse grid (with a margin for the bicubic support).
  say("terrain");
  HeightGrid coarse;
  if (o.dem_path.empty()) {
    const double m = 3 * o.procedural.coarse_spacing_m;
    coarse = BuildProceduralCoarse(o, x0 - m, y0 - m, x1 + m, y1 + m, &w->plateaus_, threads);
  } else {
    auto c = BuildDemCoarse(o, w->frame_, x0 - 150, y0 - 150, x1 + 150, y1 + 150);
    if (!c.ok()) return c.status();
    coarse = std::move(*c);
  }
  // 2. Refine to render resolution, plus seeded micro-relief.
  HeightGrid& h = w->heights_;
  h = RefineBicubic(coarse, x0, y0, x1, y1, res);
  const uint64_t seed = Hash64(o.seed * 31 + 5);
  if (o.micro_relief_m > 0) {
    const int octaves = std::max(1, static_cast<int>(std::log2(o.micro_relief_wavelength_m / (2 * res))) + 1);
    ParallelFor(0, h.ny, threads, [&](int j) {
      for (int i = 0; i < h.nx; ++i) {
        const double lam = o.micro_relief_wavelength_m;
        h.at(i, j) += static_cast<float>(o.micro_relief_m * Fbm(h.x(i) / lam, h.y(j) / lam, octaves, 0.5, seed));
      }
    });
  }
  for (Plateau& p : w->plateaus_) p.z = h.Bilinear(p.x, p.y);
  // 3. Obstacles.
  say("obstacles");
  PlaceObstacles(o, h, w->plateaus_, &w->obstacles_);
  const std::vector<int32_t> obstacle_id = StampObstacles(w->obstacles_, &h);

  // 4. Appearance.
  say("appearance");
  Grid<uint8_t> tex(h.nx, h.ny, h.x0, h.y0, res);
  std::optional<GeoRaster> ortho;
  if (!o.appearance.ortho_path.empty()) {
    auto r = GeoRaster::Open(o.appearance.ortho_path);
    if (!r.ok()) return r.status();
    ortho.emplace(std::move(*r));
  }
  if (ortho) {
    // Pixel coordinates on a lattice every 8 texels, interpolated between
    // (the CRS mapping is smooth at that scale).
    const int step = 8;
    const int lx = (h.nx + step - 1) / step + 1, ly = (h.ny + step - 1) / step + 1;
    Grid<float> pc(lx, ly, h.x0, h.y0, step * res), pr(lx, ly, h.x0, h.y0, step * res);
    double cmin = 1e300, cmax = -1e300, rmin = 1e300, rmax = -1e300;
    for (int j = 0; j < ly; ++j)
      for (int i = 0; i < lx; ++i) {
        const Geodetic geo = w->frame_.ToGeodetic({pc.x(i), pc.y(j), 0});
        const auto p = ortho->PixelOf(geo.lat_deg, geo.lon_deg);
        if (!p || p->x() < 0 || p->y() < 0 || p->x() > ortho->info().width - 1 || p->y() > ortho->info().height - 1) {
          return Status::Error(o.appearance.ortho_path + ": orthoimage does not cover the world at lat " +
                               Str(geo.lat_deg) + ", lon " + Str(geo.lon_deg));
        }
        pc.at(i, j) = static_cast<float>(p->x());
        pr.at(i, j) = static_cast<float>(p->y());
        cmin = std::min(cmin, p->x()); cmax = std::max(cmax, p->x());
        rmin = std::min(rmin, p->y()); rmax = std::max(rmax, p->y());
      }
    const int c0 = static_cast<int>(cmin) - 1, r0 = static_cast<int>(rmin) - 1;
    TD_RETURN_IF_ERROR(ortho->LoadWindow(c0, r0, static_cast<int>(cmax) + 3 - c0, static_cast<int>(rmax) + 3 - r0));
    const auto [lo, hi] = ortho->LoadedRange();
    const double scale = hi > 255.5 ? 1.0 / 65535.0 : 1.0 / 255.0;  // 16- or 8-bit imagery
    for (int j = 0; j < h.ny; ++j)
      for (int i = 0; i < h.nx; ++i) {
        const double x = std::min(h.x(i), pc.x_max()), y = std::min(h.y(j), pc.y_max());
        const double c = std::clamp(pc.Bilinear(x, y), 0.0, ortho->info().width - 1.001);
        const double r = std::clamp(pr.Bilinear(x, y), 0.0, ortho->info().height - 1.001);
        const auto v = ortho->SampleBilinear(c, r);
        tex.at(i, j) = static_cast<uint8_t>(std::clamp(std::lround(255.0 * (v ? *v * scale : 0.0)), 0L, 255L));
      }
  } else {
    std::mt19937_64 rng(Hash64(o.seed * 31 + 6));
    std::uniform_real_distribution<double> u01(0, 1);
    std::vector<Road> roads;
    for (int k = 0; k < o.appearance.roads; ++k) {
      const double th = u01(rng) * M_PI;
      roads.push_back({(u01(rng) - 0.5) * o.size_east_m * 0.8, (u01(rng) - 0.5) * o.size_north_m * 0.8,
                       std::cos(th), std::sin(th), 4 + 3 * u01(rng), 5 + 25 * u01(rng), 60 + 100 * u01(rng)});
    }
    const double az = o.appearance.sun_azimuth_deg * kRadPerDeg, el = o.appearance.sun_elevation_deg * kRadPerDeg;
    const Eigen::Vector3d sun(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
    const double ambient = 0.35;
    const double flat = ambient + (1 - ambient) * sun.z();
    const uint64_t tseed = Hash64(o.seed * 31 + 7);
    ParallelFor(0, h.ny, threads, [&](int j) {
      for (int i = 0; i < h.nx; ++i) {
        const int ia = std::max(i - 1, 0), ib = std::min(i + 1, h.nx - 1);
        const int ja = std::max(j - 1, 0), jb = std::min(j + 1, h.ny - 1);
        const double gx = (h.at(ib, j) - h.at(ia, j)) / ((ib - ia) * res);
        const double gy = (h.at(i, jb) - h.at(i, ja)) / ((jb - ja) * res);
        const Eigen::Vector3d n = Eigen::Vector3d(-gx, -gy, 1).normalized();
        const double slope = std::acos(n.z());
        const double x = h.x(i), y = h.y(j);
        const int32_t id = obstacle_id[static_cast<size_t>(j) * h.nx + i];
        double albedo = id ? ObstacleAlbedo(w->obstacles_[id - 1], id - 1, x, y, tseed)
                           : ProceduralAlbedo(o, roads, x, y, slope, tseed);
        float t_albedo, t_weight;
        if (o.target.enabled && TargetAlbedo(o.target, x, y, res, &t_albedo, &t_weight)) {
          albedo = t_weight * t_albedo + (1 - t_weight) * albedo;
        }
        const double shade = (ambient + (1 - ambient) * std::max(0.0, n.dot(sun))) / flat;
        tex.at(i, j) = static_cast<uint8_t>(std::clamp(std::lround(255.0 * albedo * shade), 0L, 255L));
      }
    });
  }
  say("mip-maps");
  w->mips_ = BuildMips(std::move(tex));
  w->raycaster_ = std::make_unique<Raycaster>(w->heights_);
  return w;
}

}  // namespace touchdown::sim
