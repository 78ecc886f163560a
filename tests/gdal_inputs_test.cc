// DEM and orthoimage inputs through GDAL: projected CRS, integer heights,
// nodata, truncation, RGB orthoimages in another CRS.

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>

#include "sim/world.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

std::string Tmp(const std::string& name) {
  return (fs::temp_directory_path() / ("td_gdal_" + std::to_string(::getpid()) + "_" + name)).string();
}

// UTM zone 10N Int16 DEM around (37.0 N, -122.0 E): height = 100 + x/10 m
// (x = easting offset), 30 m posts; optional nodata block.
std::string WriteUtmDem(bool nodata_centre) {
  GDALAllRegister();
  OGRSpatialReference utm;
  utm.SetWellKnownGeogCS("WGS84");
  utm.SetUTM(10, TRUE);
  OGRSpatialReference geo;
  geo.SetWellKnownGeogCS("WGS84");
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  auto* ct = OGRCreateCoordinateTransformation(&geo, &utm);
  double e = -122.0, n = 37.0;
  ct->Transform(1, &e, &n);
  OGRCoordinateTransformation::DestroyCT(ct);
  const int size = 80;
  const std::string path = Tmp(nodata_centre ? "dem_nodata.tif" : "dem.tif");
  GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(path.c_str(), size, size, 1, GDT_Int16, nullptr);
  double gt[6] = {e - 1200, 30, 0, n + 1200, 0, -30};
  ds->SetGeoTransform(gt);
  char* wkt = nullptr;
  utm.exportToWkt(&wkt);
  ds->SetProjection(wkt);
  CPLFree(wkt);
  std::vector<int16_t> v(size * size);
  for (int r = 0; r < size; ++r)
    for (int c = 0; c < size; ++c) v[r * size + c] = static_cast<int16_t>(100 + (c * 30 - 1200) / 10);
  if (nodata_centre)
    for (int r = 38; r < 42; ++r)
      for (int c = 38; c < 42; ++c) v[r * size + c] = -32768;
  ds->GetRasterBand(1)->SetNoDataValue(-32768);
  EXPECT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Write, 0, 0, size, size, v.data(), size, size, GDT_Int16, 0, 0), CE_None);
  GDALClose(ds);
  return path;
}

sim::WorldOptions Options(const std::string& dem) {
  sim::WorldOptions o;
  o.origin = {37.0, -122.0, 0.0};
  o.size_east_m = o.size_north_m = 300;
  o.dem_path = dem;
  o.micro_relief_m = 0;
  o.obstacles = {0, 0, 0, 0, 15};
  return o;
}

TEST(GdalInputs, ProjectedIntegerDemGivesTheRightSurface) {
  auto w = sim::World::Build(Options(WriteUtmDem(false)));
  ASSERT_TRUE(w.ok()) << w.status().message();
  // Height rises 1 m per 10 m east (UTM and ENU axes agree to ~1 deg here).
  const double slope = ((*w)->HeightAt(100, 0) - (*w)->HeightAt(-100, 0)) / 200;
  EXPECT_NEAR(slope, 0.1, 0.003);
  EXPECT_NEAR((*w)->HeightAt(0, 0), 100, 1.5);
}

TEST(GdalInputs, NodataUnderTheWorldIsAnErrorNamingTheFile) {
  const std::string path = WriteUtmDem(true);
  auto w = sim::World::Build(Options(path));
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("nodata under the world"), std::string::npos) << w.status().message();
  EXPECT_NE(w.status().message().find(path), std::string::npos);
}

TEST(GdalInputs, TruncatedDemIsAnError) {
  const std::string src = WriteUtmDem(false), dst = Tmp("truncated.tif");
  {
    std::ifstream in(src, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(dst, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  }
  auto w = sim::World::Build(Options(dst));
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find(dst), std::string::npos) << w.status().message();
}

TEST(GdalInputs, RgbOrthoimageInGeographicCrsIsDrapedAsGrey) {
  GDALAllRegister();
  const std::string path = Tmp("ortho.tif");
  const int size = 400;
  GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(path.c_str(), size, size, 3, GDT_Byte, nullptr);
  const double deg = 1e-5;  // ~1 m
  double gt[6] = {-122.0 - 200 * deg, deg, 0, 37.0 + 200 * deg, 0, -deg};
  ds->SetGeoTransform(gt);
  OGRSpatialReference geo;
  geo.SetWellKnownGeogCS("WGS84");
  char* wkt = nullptr;
  geo.exportToWkt(&wkt);
  ds->SetProjection(wkt);
  CPLFree(wkt);
  // West half dark red, east half light grey.
  for (int b = 1; b <= 3; ++b) {
    std::vector<uint8_t> v(size * size);
    for (int r = 0; r < size; ++r)
      for (int c = 0; c < size; ++c) v[r * size + c] = c < size / 2 ? (b == 1 ? 120 : 0) : 200;
    ASSERT_EQ(ds->GetRasterBand(b)->RasterIO(GF_Write, 0, 0, size, size, v.data(), size, size, GDT_Byte, 0, 0), CE_None);
  }
  GDALClose(ds);
  sim::WorldOptions o;
  o.origin = {37.0, -122.0, 0.0};
  o.size_east_m = o.size_north_m = 200;
  o.appearance.ortho_path = path;
  o.obstacles = {0, 0, 0, 0, 15};
  auto w = sim::World::Build(o);
  ASSERT_TRUE(w.ok()) << w.status().message();
  EXPECT_NEAR((*w)->Appearance(-50, 0, 0.25), 40.0 / 255, 0.01);   // (120 + 0 + 0) / 3
  EXPECT_NEAR((*w)->Appearance(50, 0, 0.25), 200.0 / 255, 0.01);
  // An orthoimage that does not cover the world.
  o.size_east_m = o.size_north_m = 1000;
  w = sim::World::Build(o);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("does not cover"), std::string::npos);
}

}  // namespace
}  // namespace touchdown
