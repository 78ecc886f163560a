#pragma once
// The simulated world (DESIGN §4): a height field at render resolution (the
// ground truth), an appearance texture with its mip-maps, obstacles, an
// optional landing target, and the geodetic frame they live in.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "modules/common/geodesy.h"
#include "modules/common/status.h"
#include "sim/grid.h"
#include "sim/raycaster.h"

namespace touchdown::sim {

struct ProceduralTerrainOptions {
  double relief_m = 50;               // amplitude of the rolling hills
  double hill_wavelength_m = 700;     // largest hill wavelength
  double ridge_height_m = 20;         // height of ridge crests
  double ridge_wavelength_m = 900;
  double roughness_m = 0.8;           // natural ground's 20-50 m undulation (rough enough to be unsafe)
  double roughness_wavelength_m = 30;
  int plateaus = 10;                  // flat discs suitable for landing
  double plateau_radius_min_m = 15;
  double plateau_radius_max_m = 35;
  int ramps = 9;                      // planar slopes, grades 1..35 deg in turn
  double ramp_size_m = 50;            // side of each planar ramp
  double coarse_spacing_m = 4;        // large-scale relief computed at this spacing, refined bicubically
  Status Validate() const;
};

struct ObstacleOptions {
  int buildings = 10;            // boxes, 6-20 m wide, 3-10 m tall
  int trees = 120;               // cones and cylinders, radius 1.5-4 m, 4-12 m tall
  int rocks = 300;               // half-ellipsoids 0.2-1 m tall
  int rocks_per_rough_plateau = 3;  // every other plateau gets rocks (unsafe on purpose)
  double target_clear_radius_m = 15;  // nothing is placed this close to the target
  Status Validate() const;
};

struct TargetOptions {
  bool enabled = false;
  double east_m = 0, north_m = 0;  // centre in the world frame
  int squares_x = 6, squares_y = 6;
  double square_m = 1.0;
  double yaw_deg = 0;              // rotation of the board's x axis from east, counter-clockwise
  Status Validate() const;
};

struct AppearanceOptions {
  std::string ortho_path;          // GeoTIFF (any CRS, RGB or grey); empty = procedural texture
  int roads = 4;
  double field_size_m = 90;        // typical field (texture patch) size
  double detail_contrast = 0.18;   // amplitude of fine texture, albedo units
  double sun_azimuth_deg = 135;    // clockwise from north
  double sun_elevation_deg = 50;
  Status Validate() const;
};

struct WorldOptions {
  Geodetic origin{37.0, -122.0, 0.0};  // ENU origin = world centre
  uint64_t seed = 1;
  double size_east_m = 1000;           // extent, centred on the origin
  double size_north_m = 1000;
  double resolution_m = 0.25;          // render resolution of height and texture
  std::string dem_path;                // GDAL DEM (DTED, GeoTIFF); empty = procedural
  ProceduralTerrainOptions procedural;
  double micro_relief_m = 0.03;            // amplitude of seeded fractal micro-relief
  double micro_relief_wavelength_m = 8;    // its longest wavelength
  ObstacleOptions obstacles;
  AppearanceOptions appearance;
  TargetOptions target;
  int threads = 0;                     // for building; 0 = all cores
  Status Validate() const;
};

struct Obstacle {
  enum class Kind { kBuilding, kTree, kRock };
  Kind kind;
  double x, y;           // [m] centre
  double half_length, half_width;  // [m] (radius for trees and rocks)
  double yaw;            // [rad]
  double height;         // [m] above base
  double base_z;         // [m] ground height it stands on
};

struct Plateau {
  double x, y, radius, z;
  bool clear;  // no rocks placed on it
};

class World {
 public:
  using Progress = std::function<void(const std::string& stage)>;
  static StatusOr<std::unique_ptr<World>> Build(const WorldOptions& options, const Progress& progress = {});
  // A world from given grids (same geometry), for tests with exact surfaces.
  static std::unique_ptr<World> FromGrids(const Geodetic& origin, HeightGrid heights, Grid<uint8_t> appearance);

  const WorldOptions& options() const { return options_; }
  const LocalFrame& frame() const { return frame_; }
  const HeightGrid& heights() const { return heights_; }
  const Raycaster& raycaster() const { return *raycaster_; }
  const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  const std::vector<Plateau>& plateaus() const { return plateaus_; }

  bool Contains(double x, double y) const { return heights_.Contains(x, y); }
  // Ground height [m, ENU z] at (x, y); the caller checks Contains.
  double HeightAt(double x, double y) const { return heights_.Bilinear(x, y); }

  // Albedo*shading in [0, 1] at (x, y), filtered over a footprint of
  // `footprint_m` (trilinear mip-mapping).
  float Appearance(double x, double y, double footprint_m) const;
  const std::vector<Grid<uint8_t>>& appearance_mips() const { return mips_; }

 private:
  World() = default;
  WorldOptions options_;
  LocalFrame frame_{Geodetic{}};
  HeightGrid heights_;
  std::vector<Grid<uint8_t>> mips_;
  std::unique_ptr<Raycaster> raycaster_;
  std::vector<Obstacle> obstacles_;
  std::vector<Plateau> plateaus_;
};

// Mip pyramid by 2x2 box filtering; level k has spacing 2^k * base spacing.
std::vector<Grid<uint8_t>> BuildMips(Grid<uint8_t> base);

}  // namespace touchdown::sim
