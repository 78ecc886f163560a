#pragma once
// Map export for GIS tools (DESIGN §7): a multi-band GeoTIFF (elevation,
// variance, appearance, landing score, candidate mask, source level; NaN
// nodata where unknown; local tmerc CRS of DESIGN §3) with overviews made
// of the map's own coarser levels, a PNG hillshade with appearance and
// candidates drawn, and a PLY point cloud. Each output pixel comes from the
// finest level that knows the ground there (issue 28: flown high, the map
// holds its cells in the coarser levels and a finest-level export was empty).

#include <array>
#include <optional>
#include <string>

#include "map/elevation_map.h"
#include "map/landing.h"
#include "modules/common/geodesy.h"
#include "modules/common/status.h"

namespace touchdown::map {

struct ExportOptions {
  // The output grid: 0 = the finest level that holds any known cell;
  // otherwise the coarsest level whose cell is at or below this. Each pixel
  // takes the finest level at or coarser than the grid's that knows it
  // (the value is that cell's, never interpolated across levels).
  double resolution_m = 0;
  int level = -1;  // >= 0: exactly this level, nothing from the others (not with resolution_m)
  bool overviews = true;  // MapRaster::overviews: one raster per coarser level (the GeoTIFF's overviews)
  // The raster covers every block's bounding box: a map whose blocks lie
  // far apart (two flights 100 km apart, or a damaged snapshot) would need
  // more than this many pixels per band and is refused, naming the extent
  // (64 M: 2 x 2 km at 0.25 m, 1.3 GB over the five bands).
  double max_pixels = 64e6;
  Status Validate() const;
};

// A raster of the whole map (all blocks' bounding box) on one level's grid.
struct MapRaster {
  int width = 0, height = 0;
  double x0 = 0, y_top = 0, cell_m = 1;  // west edge, north edge [m, ENU], cell size
  int level = 0;                          // the grid's level
  // Row 0 = north; NaN = unknown. variance is the source cell's (1/w);
  // source_level the level each known pixel came from.
  std::vector<float> elevation, variance, appearance, score, candidate, source_level;
  // The same extent on each coarser level's grid (factors 2, 4, ...): the
  // GeoTIFF's overviews, from the map's own levels, not resampled.
  std::vector<MapRaster> overviews;
  // The candidate sites' centres, best first, and the block size: what the
  // PNG outlines. With them the raster is a self-contained copy, drawn and
  // encoded outside the map's lock (the monitor's live map).
  std::vector<Eigen::Vector2d> candidates;
  double block_m = 5;
};
// Errors: the raster would exceed options.max_pixels.
StatusOr<MapRaster> Rasterise(const ElevationMap& map, const LandingScorer& scorer, const ExportOptions& options);

// Of the pixels with a landing score (the blocks the map has seen): how
// many have an elevation, and how many of those came from each level.
// A block is scored whole, but the camera's footprint and the depth's
// parallax gates (the ground at a flight's ends seen from short baselines)
// cut the blocks at the swath's edge: their unseen part is rightly unknown,
// and caps known_fraction well below 1 (0.89 over a 60-frame, 150 m wide
// swath from 120 m, where no unknown pixel held any point at any level). `enclosed` counts the scored pixels
// inside the known ground, its closing by a disc of `enclosure_m` (holes
// and notches narrower than that: speckle), and `enclosed_known` those of
// them with an elevation; the footprint's outline does not count against it.
struct RasterCoverage {
  size_t scored = 0, known = 0;
  size_t enclosed = 0, enclosed_known = 0;
  std::array<size_t, kLevels> from_level{};
  double known_fraction() const { return scored ? static_cast<double>(known) / scored : 0.0; }
  double enclosed_known_fraction() const { return enclosed ? static_cast<double>(enclosed_known) / enclosed : 0.0; }
};
RasterCoverage Coverage(const MapRaster& raster, double enclosure_m = 5.0);

// Bands: 1 elevation [m] above the WGS84 ellipsoid (from the local ENU through
// the frame: ENU up + origin height falls d^2 / 2R short, 1.96 m at 5 km), 2 variance [m^2],
// 3 appearance [0, 1], 4 landing score (lower is better), 5 candidate (0/1),
// 6 source level (0 = finest). Overviews: raster.overviews.
Status WriteMapGeoTiff(const std::string& path, const MapRaster& raster, const LocalFrame& frame);
// `crs` for `touchdown export --crs`: "utm" (the UTM zone of `frame`'s origin,
// EPSG:326zz north / 327zz south) or anything GDAL reads as a CRS
// ("EPSG:32610"); the EPSG-style name GDAL will write, or an error naming it.
StatusOr<std::string> ResolveCrs(const std::string& crs, const LocalFrame& frame);
// WriteMapGeoTiff, then warped (nearest neighbour, so every value is one of
// the map's) into `crs` as `path`: the bands, their names and metadata as
// WriteMapGeoTiff's, without the overviews (a warp would resample them).
Status WriteMapGeoTiffIn(const std::string& path, const MapRaster& raster, const LocalFrame& frame, const std::string& crs);
// Hillshade x appearance, candidate sites outlined in green, the best in red;
// `overlay_xy` (e.g. a trajectory) drawn in yellow, `mark` (e.g. the landing point) as a magenta ring.
Status WriteMapPng(const std::string& path, const MapRaster& raster, const std::vector<Eigen::Vector2d>& overlay_xy = {},
                   const std::optional<Eigen::Vector2d>& mark = std::nullopt);
// The same image PNG-encoded in memory (the monitor's live map); empty when the map is.
std::vector<uint8_t> MapPngBytes(const MapRaster& raster, const std::vector<Eigen::Vector2d>& overlay_xy = {});
// ASCII PLY: one vertex per known pixel, grey from appearance, with its source level.
Status WriteMapPly(const std::string& path, const MapRaster& raster);

// `candidates.json`: the scorer's candidates, best first, each an object of
// east_m, north_m (ENU), lat_deg, lon_deg, elevation_m (height above the
// WGS84 ellipsoid, as the GeoTIFF's band 1), up_m (the map's local ENU up),
// score and every score term; doubles round-trip exactly, unknown values are null.
std::string CandidatesJson(const ElevationMap& map, const LandingScorer& scorer, const LocalFrame& frame);
Status WriteCandidatesJson(const std::string& path, const ElevationMap& map, const LandingScorer& scorer, const LocalFrame& frame);

}  // namespace touchdown::map
