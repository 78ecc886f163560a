#include "sim/georaster.h"

#include "sim/grid.h"

#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <vector>

namespace touchdown::sim {

struct GeoRaster::Impl {
  OGRCoordinateTransformation* wgs84_to_raster = nullptr;  // owned
  std::string path;
  int win_col0 = 0, win_row0 = 0, win_w = 0, win_h = 0;
  std::vector<float> window;
  double inv_gt[6] = {};
  ~Impl() {
    if (wgs84_to_raster) OGRCoordinateTransformation::DestroyCT(wgs84_to_raster);
  }
};

namespace {
void RegisterGdalOnce() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);  // errors come back as Status
  });
}
std::string LastGdalError() {
  const char* msg = CPLGetLastErrorMsg();
  return (msg && *msg) ? std::string(": ") + msg : std::string();
}
}  // namespace

GeoRaster::GeoRaster() : impl_(std::make_unique<Impl>()) {}
GeoRaster::GeoRaster(GeoRaster&&) noexcept = default;
GeoRaster& GeoRaster::operator=(GeoRaster&&) noexcept = default;
GeoRaster::~GeoRaster() = default;

StatusOr<GeoRaster> GeoRaster::Open(const std::string& path) {
  RegisterGdalOnce();
  CPLErrorReset();
  std::unique_ptr<GDALDataset> ds(
      static_cast<GDALDataset*>(GDALOpen(path.c_str(), GA_ReadOnly)));
  if (!ds) return Status::Error(path + ": cannot open as a raster" + LastGdalError());
  GeoRaster r;
  r.impl_->path = path;
  GeoRasterInfo& info = r.info_;
  info.path = path;
  info.width = ds->GetRasterXSize();
  info.height = ds->GetRasterYSize();
  info.bands = ds->GetRasterCount();
  if (info.bands < 1 || info.width < 2 || info.height < 2) {
    return Status::Error(path + ": raster has no usable band or is smaller than 2x2 pixels");
  }
  if (ds->GetGeoTransform(info.geotransform) != CE_None) {
    return Status::Error(path + ": raster has no georeference (geotransform)");
  }
  if (!GDALInvGeoTransform(info.geotransform, r.impl_->inv_gt)) {
    return Status::Error(path + ": geotransform is not invertible");
  }
  const OGRSpatialReference* srs = ds->GetSpatialRef();
  if (!srs) return Status::Error(path + ": raster has no coordinate reference system");
  info.geographic = srs->IsGeographic();
  OGRSpatialReference wgs84;
  wgs84.SetWellKnownGeogCS("WGS84");
  wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  OGRSpatialReference raster_srs(*srs);
  raster_srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  r.impl_->wgs84_to_raster = OGRCreateCoordinateTransformation(&wgs84, &raster_srs);
  if (!r.impl_->wgs84_to_raster) {
    return Status::Error(path + ": cannot transform WGS84 into the raster's CRS" + LastGdalError());
  }
  int has_nodata = 0;
  info.nodata = ds->GetRasterBand(1)->GetNoDataValue(&has_nodata);
  info.has_nodata = has_nodata != 0;
  const double* gt = info.geotransform;
  info.pixel_size_x = std::abs(gt[1]);
  info.pixel_size_y = std::abs(gt[5]);
  if (info.geographic) {
    info.first_post_lon_deg = gt[0] + 0.5 * gt[1] + 0.5 * gt[2];
    info.first_post_lat_deg = gt[3] + 0.5 * gt[4] + 0.5 * gt[5];
    info.last_post_lon_deg = gt[0] + (info.width - 0.5) * gt[1] + (info.height - 0.5) * gt[2];
    info.last_post_lat_deg = gt[3] + (info.width - 0.5) * gt[4] + (info.height - 0.5) * gt[5];
  }
  return r;
}

std::optional<Eigen::Vector2d> GeoRaster::PixelOf(double lat_deg, double lon_deg) const {
  double x = lon_deg, y = lat_deg;
  if (!impl_->wgs84_to_raster->Transform(1, &x, &y)) return std::nullopt;
  const double* ig = impl_->inv_gt;
  return Eigen::Vector2d(ig[0] + x * ig[1] + y * ig[2] - 0.5, ig[3] + x * ig[4] + y * ig[5] - 0.5);
}

Status GeoRaster::LoadWindow(int col0, int row0, int w, int h) {
  const int c0 = std::max(0, col0), r0 = std::max(0, row0);
  const int c1 = std::min(info_.width, col0 + w), r1 = std::min(info_.height, row0 + h);
  if (c1 <= c0 || r1 <= r0) return Status::Error(info_.path + ": requested window is outside the raster");
  CPLErrorReset();
  std::unique_ptr<GDALDataset> ds(
      static_cast<GDALDataset*>(GDALOpen(info_.path.c_str(), GA_ReadOnly)));
  if (!ds) return Status::Error(info_.path + ": cannot reopen" + LastGdalError());
  const int ww = c1 - c0, hh = r1 - r0;
  std::vector<float> sum(static_cast<size_t>(ww) * hh, 0.0f), band(sum.size());
  std::vector<uint8_t> invalid(sum.size(), 0);
  for (int b = 1; b <= info_.bands; ++b) {
    GDALRasterBand* rb = ds->GetRasterBand(b);
    if (rb->RasterIO(GF_Read, c0, r0, ww, hh, band.data(), ww, hh, GDT_Float32, 0, 0) != CE_None) {
      return Status::Error(info_.path + ": cannot read pixels (truncated or corrupt?)" + LastGdalError());
    }
    int has = 0;
    const double nd = rb->GetNoDataValue(&has);
    for (size_t k = 0; k < band.size(); ++k) {
      if ((has && band[k] == static_cast<float>(nd)) || !std::isfinite(band[k])) invalid[k] = 1;
      sum[k] += band[k];
    }
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (size_t k = 0; k < sum.size(); ++k) sum[k] = invalid[k] ? nan : sum[k] / info_.bands;
  impl_->window = std::move(sum);
  impl_->win_col0 = c0;
  impl_->win_row0 = r0;
  impl_->win_w = ww;
  impl_->win_h = hh;
  return Status::Ok();
}

bool GeoRaster::IsLoaded(int col, int row) const {
  return col >= impl_->win_col0 && row >= impl_->win_row0 && col < impl_->win_col0 + impl_->win_w &&
         row < impl_->win_row0 + impl_->win_h;
}

float GeoRaster::Pixel(int col, int row) const {
  return impl_->window[static_cast<size_t>(row - impl_->win_row0) * impl_->win_w + (col - impl_->win_col0)];
}

std::optional<double> GeoRaster::SampleBilinear(double col, double row) const {
  const int i = static_cast<int>(std::floor(col)), j = static_cast<int>(std::floor(row));
  if (!IsLoaded(i, j) || !IsLoaded(i + 1, j + 1)) return std::nullopt;
  const double a = col - i, b = row - j;
  const double v = (1 - b) * ((1 - a) * Pixel(i, j) + a * Pixel(i + 1, j)) +
                   b * ((1 - a) * Pixel(i, j + 1) + a * Pixel(i + 1, j + 1));
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<double> GeoRaster::SampleBicubic(double col, double row) const {
  const int i = static_cast<int>(std::floor(col)), j = static_cast<int>(std::floor(row));
  if (!IsLoaded(i - 1, j - 1) || !IsLoaded(i + 2, j + 2)) return std::nullopt;
  double wx[4], wy[4];
  CatmullRomWeights(col - i, wx);
  CatmullRomWeights(row - j, wy);
  double s = 0;
  for (int b = 0; b < 4; ++b) {
    double r = 0;
    for (int a = 0; a < 4; ++a) r += wx[a] * Pixel(i - 1 + a, j - 1 + b);
    s += wy[b] * r;
  }
  if (!std::isfinite(s)) return std::nullopt;
  return s;
}

std::pair<double, double> GeoRaster::LoadedRange() const {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (float v : impl_->window) {
    if (std::isfinite(v)) {
      lo = std::min<double>(lo, v);
      hi = std::max<double>(hi, v);
    }
  }
  return {lo, hi};
}

}  // namespace touchdown::sim
