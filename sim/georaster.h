#pragma once
// Read access to a GDAL raster (DEM or orthoimage) in any CRS GDAL knows,
// addressed by WGS84 coordinates. No GDAL types cross this header.

#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "modules/common/status.h"

namespace touchdown::sim {

struct GeoRasterInfo {
  std::string path;
  int width = 0, height = 0, bands = 0;
  bool geographic = false;     // CRS in degrees (DTED, EPSG:4326) or projected
  double geotransform[6] = {};  // GDAL's: x = gt0 + col*gt1 + row*gt2 (pixel corner)
  bool has_nodata = false;
  double nodata = 0;
  // Geographic coordinates of the centre of pixel (0, 0) and of the last
  // pixel (width-1, height-1), for rasters in a geographic CRS.
  double first_post_lon_deg = 0, first_post_lat_deg = 0;
  double last_post_lon_deg = 0, last_post_lat_deg = 0;
  double pixel_size_x = 0, pixel_size_y = 0;  // CRS units (deg or m), positive

  // Pixel-centre coordinates (col, row; 0, 0 = centre of the first pixel) of
  // a point in the raster's own CRS, for north-up rasters (no rotation terms).
  Eigen::Vector2d PixelOfCrs(double x, double y) const {
    return {(x - geotransform[0]) / geotransform[1] - 0.5, (y - geotransform[3]) / geotransform[5] - 0.5};
  }
};

class GeoRaster {
 public:
  // Opens `path` and reads its georeference. Errors name the file: missing,
  // not a raster, no georeference, unsupported CRS.
  static StatusOr<GeoRaster> Open(const std::string& path);
  GeoRaster(GeoRaster&&) noexcept;
  GeoRaster& operator=(GeoRaster&&) noexcept;
  ~GeoRaster();

  const GeoRasterInfo& info() const { return info_; }

  // Pixel-centre coordinates (col, row) of a WGS84 point (0, 0 = centre of
  // the first pixel); nullopt when the CRS transform fails.
  std::optional<Eigen::Vector2d> PixelOf(double lat_deg, double lon_deg) const;

  // Reads pixels [col0, col0+w) x [row0, row0+h) (clipped to the raster)
  // into memory as float, averaging bands to grey; nodata becomes NaN.
  // Truncated or corrupt files are reported here, naming the file.
  Status LoadWindow(int col0, int row0, int w, int h);
  // Loads the whole raster.
  Status LoadAll() { return LoadWindow(0, 0, info_.width, info_.height); }

  // Bicubic / bilinear interpolation at pixel-centre coordinates from the
  // loaded window; nullopt when the support leaves the window or touches nodata.
  std::optional<double> SampleBicubic(double col, double row) const;
  std::optional<double> SampleBilinear(double col, double row) const;
  // Value of one loaded pixel (NaN for nodata); the pixel must be loaded.
  float Pixel(int col, int row) const;
  bool IsLoaded(int col, int row) const;

  // Minimum and maximum of the valid values in the loaded window.
  std::pair<double, double> LoadedRange() const;

 private:
  GeoRaster();
  struct Impl;
  GeoRasterInfo info_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace touchdown::sim
