#include "sim/geotiff.h"

#include <gdal_priv.h>

#include <limits>
#include <mutex>
#include <vector>

namespace touchdown::sim {
namespace {
template <typename T>
Status Write(const std::string& path, const Grid<T>& g, const std::string& wkt, GDALDataType type,
             const std::vector<T>& flipped, const std::string& description) {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
  GDALDriver* drv = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!drv) return Status::Error("GDAL has no GTiff driver");
  char** opts = nullptr;
  opts = CSLSetNameValue(opts, "COMPRESS", "DEFLATE");
  opts = CSLSetNameValue(opts, "TILED", "YES");
  opts = CSLSetNameValue(opts, "PREDICTOR", type == GDT_Float32 ? "3" : "2");
  if (static_cast<double>(g.nx) * g.ny * sizeof(T) > 3.5e9) opts = CSLSetNameValue(opts, "BIGTIFF", "YES");
  GDALDataset* ds = drv->Create(path.c_str(), g.nx, g.ny, 1, type, opts);
  CSLDestroy(opts);
  if (!ds) return Status::Error(path + ": cannot create GeoTIFF");
  const double s = g.spacing;
  double gt[6] = {g.x0 - 0.5 * s, s, 0, g.y_max() + 0.5 * s, 0, -s};
  ds->SetGeoTransform(gt);
  ds->SetProjection(wkt.c_str());
  GDALRasterBand* band = ds->GetRasterBand(1);
  if (type == GDT_Float32) band->SetNoDataValue(std::numeric_limits<double>::quiet_NaN());
  if (!description.empty()) band->SetDescription(description.c_str());
  const CPLErr err = band->RasterIO(GF_Write, 0, 0, g.nx, g.ny, const_cast<T*>(flipped.data()), g.nx, g.ny, type, 0, 0);
  GDALClose(ds);
  if (err != CE_None) return Status::Error(path + ": cannot write GeoTIFF pixels");
  return Status::Ok();
}
template <typename T>
std::vector<T> Flip(const Grid<T>& g, double offset) {
  std::vector<T> out(g.values.size());
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i) out[static_cast<size_t>(g.ny - 1 - j) * g.nx + i] = static_cast<T>(g.at(i, j) + offset);
  return out;
}
}  // namespace

Status WriteGeoTiff(const std::string& path, const Grid<float>& g, const std::string& wkt, double offset,
                    const std::string& description) {
  return Write(path, g, wkt, GDT_Float32, Flip(g, offset), description);
}

Status WriteGeoTiff(const std::string& path, const Grid<uint8_t>& g, const std::string& wkt,
                    const std::string& description) {
  return Write(path, g, wkt, GDT_Byte, Flip(g, 0.0), description);
}

}  // namespace touchdown::sim
