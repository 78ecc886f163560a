#include "map/snapshot.h"

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <climits>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>
#include <tuple>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <nlohmann/json.hpp>

#include "map/export.h"
#include "map/test_points.h"

namespace touchdown::map {
namespace {
namespace fs = std::filesystem;

const Geodetic kOrigin{37.5, -122.25, 12.0};

PointBatch Surface(double x0, double y0, double x1, double y1, double step, double sigma, double slope_x, uint64_t seed = 1) {
  return testing::SurfacePoints(x0, y0, x1, y1, step, sigma, [&](double x, double) { return 30 + slope_x * x; }, seed);
}

std::string Tmp(const std::string& name) {
  return (fs::temp_directory_path() / ("td_map_" + std::to_string(::getpid()) + "_" + name)).string();
}

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

TEST(Snapshot, RoundTripIsBitIdentical) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(Surface(0, 0, 40, 30, 0.2, 0.03, 0.02), 5).ok());
  map.AddTargetDetection({10, 10}, 0.25f);
  const std::string a = Tmp("a.tdmap"), b = Tmp("b.tdmap");
  ASSERT_TRUE(SaveSnapshot(a, map, kOrigin).ok());
  ElevationMap loaded({});
  auto info = LoadSnapshot(a, &loaded, &kOrigin);
  ASSERT_TRUE(info.ok()) << info.status().message();
  EXPECT_EQ(info->blocks, map.block_count());
  ASSERT_TRUE(SaveSnapshot(b, loaded, kOrigin).ok());
  EXPECT_EQ(Bytes(a), Bytes(b));
  EXPECT_NEAR(loaded.Cell(12.3, 7.7, 0).z, map.Cell(12.3, 7.7, 0).z, 0);
  for (const Block* blk : loaded.Blocks()) {
    const Block* orig = map.Find(blk->key);
    ASSERT_NE(orig, nullptr);
    EXPECT_EQ(blk->chosen_level, orig->chosen_level);
    EXPECT_NEAR(blk->levels[0].Stats().wzz, orig->levels[0].Stats().wzz, 1e-6 * orig->levels[0].Stats().wzz);
  }
  fs::remove(a);
  fs::remove(b);
}

// The same map as an older version wrote it: version 3 without the
// levels' kernel sums, version 2 also without the per-cell batch plane.
std::string AsOlderVersion(const std::string& v4, size_t blocks, int version) {
  const size_t header = 8 + 4 + 3 * 8 + 8 + kLevels * 8 + 8;
  std::string out = v4.substr(0, header);
  out[8] = static_cast<char>(version);
  size_t pos = header;
  for (size_t blk = 0; blk < blocks; ++blk) {
    out += v4.substr(pos, 16);
    pos += 16;
    for (int l = 0; l < kLevels; ++l) {
      int32_t n;
      std::memcpy(&n, v4.data() + pos, 4);
      const size_t n2 = static_cast<size_t>(n) * n, planes = n2 * (4 + 4 + 4 + 1 + 4 + 2 + 1);
      out += v4.substr(pos, 4 + planes + (version >= 3 ? n2 : 0));
      pos += 4 + planes + n2 + 2 * sizeof(double);
    }
  }
  EXPECT_EQ(pos, v4.size() - 8);
  uint64_t h = 1469598103934665603ull;  // FNV-1a, as the snapshot's checksum
  for (const char c : out) h = (h ^ static_cast<uint8_t>(c)) * 1099511628211ull;
  out.append(reinterpret_cast<const char*>(&h), 8);
  return out;
}

// A version-2 snapshot (no per-cell batch counts) still loads, reading one
// batch per observed cell; its kernels are unknown.
TEST(Snapshot, VersionTwoLoadsWithOneBatchPerObservedCell) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(Surface(0, 0, 20, 20, 0.2, 0.03, 0.02, 1), 5).ok());
  ASSERT_TRUE(map.Insert(Surface(0, 0, 20, 20, 0.2, 0.03, 0.02, 2), 6).ok());
  const std::string path = Tmp("v2.tdmap");
  ASSERT_TRUE(SaveSnapshot(path, map, kOrigin).ok());
  const std::string v2 = AsOlderVersion(Bytes(path), map.block_count(), 2);
  std::ofstream(path, std::ios::binary | std::ios::trunc) << v2;
  ElevationMap loaded({});
  auto info = LoadSnapshot(path, &loaded, &kOrigin);
  ASSERT_TRUE(info.ok()) << info.status().message();
  EXPECT_EQ(info->blocks, map.block_count());
  const Block* orig = map.Find(map.KeyOf(10, 10));
  const Block* back = loaded.Find(map.KeyOf(10, 10));
  ASSERT_TRUE(orig && back);
  EXPECT_EQ(orig->levels[0].cells[0].batches, 2);
  EXPECT_EQ(back->levels[0].cells[0].batches, 1);
  EXPECT_EQ(back->levels[0].cells[0].z, orig->levels[0].cells[0].z);
  EXPECT_EQ(back->levels[0].Stats().batches, back->levels[0].Stats().known);
  EXPECT_TRUE(std::isnan(back->levels[0].KernelSigma(0.25)));
  fs::remove(path);
}

// Version 4 keeps each level's read-out kernel; version 3 still loads with it unknown.
TEST(Snapshot, LevelKernelsRoundTripAndVersionThreeLoadsWithoutThem) {
  ElevationMap map({});
  PointBatch b = Surface(0, 0, 20, 20, 0.2, 0.03, 0.02, 1);
  for (TerrainPoint& p : b.points) p.kernel_m = p.kernel_fine_m = 0.2f;
  ASSERT_TRUE(map.Insert(b, 5).ok());
  const Block* orig = map.Find(map.KeyOf(10, 10));
  ASSERT_NE(orig, nullptr);
  EXPECT_NEAR(orig->levels[0].KernelSigma(0.25), std::sqrt(0.04 + 0.0625 / 12), 1e-6);
  const std::string path = Tmp("v4.tdmap");
  ASSERT_TRUE(SaveSnapshot(path, map, kOrigin).ok());
  const std::string v4 = Bytes(path);
  ElevationMap loaded({});
  ASSERT_TRUE(LoadSnapshot(path, &loaded, &kOrigin).ok());
  const Block* back = loaded.Find(map.KeyOf(10, 10));
  ASSERT_NE(back, nullptr);
  for (int l = 0; l < kLevels; ++l) {
    EXPECT_EQ(back->levels[l].kernel_w, orig->levels[l].kernel_w);
    EXPECT_EQ(back->levels[l].kernel_w_var, orig->levels[l].kernel_w_var);
  }
  std::ofstream(path, std::ios::binary | std::ios::trunc) << AsOlderVersion(v4, map.block_count(), 3);
  ElevationMap old({});
  auto info = LoadSnapshot(path, &old, &kOrigin);
  ASSERT_TRUE(info.ok()) << info.status().message();
  const Block* v3 = old.Find(map.KeyOf(10, 10));
  ASSERT_NE(v3, nullptr);
  EXPECT_EQ(v3->levels[0].cells[0].batches, orig->levels[0].cells[0].batches);
  EXPECT_TRUE(std::isnan(v3->levels[0].KernelSigma(0.25)));
  fs::remove(path);
}

TEST(Snapshot, BadSnapshotsAreRejectedAndLeaveTheMapUntouched) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(Surface(0, 0, 20, 20, 0.25, 0.03, 0.0), 0).ok());
  const std::string good = Tmp("good.tdmap");
  ASSERT_TRUE(SaveSnapshot(good, map, kOrigin).ok());
  const std::string bytes = Bytes(good);
  ElevationMap target({});
  ASSERT_TRUE(target.Insert(Surface(100, 100, 110, 110, 0.25, 0.03, 0.0), 0).ok());
  const size_t before = target.block_count();
  auto try_load = [&](const std::string& content, const std::string& expect) {
    const std::string p = Tmp("bad.tdmap");
    std::ofstream(p, std::ios::binary) << content;
    auto r = LoadSnapshot(p, &target, &kOrigin);
    EXPECT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find(expect), std::string::npos) << r.status().message();
    EXPECT_EQ(target.block_count(), before);
    fs::remove(p);
  };
  try_load(bytes.substr(0, bytes.size() / 2), "checksum");
  try_load(bytes.substr(0, 20), "truncated");
  std::string corrupt = bytes;
  corrupt[corrupt.size() / 2] ^= 0x40;
  try_load(corrupt, "checksum");
  std::string version = bytes;
  version[8] = 9;
  try_load(version, "version 9");
  try_load("hello world, this is not a map at all........................................", "not a touchdown map");
  const Geodetic other{10, 10, 0};
  auto r = LoadSnapshot(good, &target, &other);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("another origin"), std::string::npos);
  EXPECT_EQ(target.block_count(), before);
  EXPECT_FALSE(LoadSnapshot(Tmp("missing.tdmap"), &target).ok());
  fs::remove(good);
}

// A snapshot with a valid checksum whose content is wrong (an edited or
// hand-made file, issue 25): a key at INT_MAX, a key twice, a NaN origin,
// a block count the file cannot hold. Each is refused by name and the map
// is untouched; blocks far apart load, score and refuse to rasterise
// without allocating by their bounding box.
std::string WithChecksum(std::string body) {
  uint64_t h = 1469598103934665603ull;
  for (char c : body) {
    h ^= static_cast<uint8_t>(c);
    h *= 1099511628211ull;
  }
  body.append(reinterpret_cast<const char*>(&h), sizeof(h));
  return body;
}

TEST(Snapshot, EditedSnapshotsWithValidChecksumsAreRefusedByName) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(Surface(0, 0, 9.9, 4.9, 0.25, 0.03, 0.0), 0).ok());  // two blocks
  ASSERT_EQ(map.block_count(), 2u);
  const std::string good = Tmp("edit.tdmap");
  ASSERT_TRUE(SaveSnapshot(good, map, kOrigin).ok());
  std::string body = Bytes(good);
  body.resize(body.size() - sizeof(uint64_t));
  // Layout: magic 8, version 4, origin 3 doubles, block size + cell sizes
  // (1 + kLevels doubles), count 8, then per block: key x, key y (int32), last update (double), levels.
  const size_t origin_at = 12, count_at = origin_at + 3 * 8 + (1 + kLevels) * 8, first_key = count_at + 8;
  const size_t block_bytes = (body.size() - first_key) / 2;
  ElevationMap target({});
  ASSERT_TRUE(target.Insert(Surface(100, 100, 110, 110, 0.25, 0.03, 0.0), 0).ok());
  const size_t before = target.block_count();
  auto expect_refused = [&](const std::string& content, const std::string& expect) {
    const std::string p = Tmp("edited.tdmap");
    std::ofstream(p, std::ios::binary) << WithChecksum(content);
    auto r = LoadSnapshot(p, &target, nullptr);
    EXPECT_FALSE(r.ok()) << expect;
    if (!r.ok()) {
      EXPECT_NE(r.status().message().find(expect), std::string::npos) << r.status().message();
    }
    EXPECT_EQ(target.block_count(), before);
    fs::remove(p);
  };
  auto put_i32 = [](std::string* s, size_t at, int32_t v) { std::memcpy(&(*s)[at], &v, sizeof(v)); };
  std::string e = body;
  put_i32(&e, first_key, INT32_MAX);
  expect_refused(e, "beyond map.max_abs_coordinate_m");
  e = body;  // the second block's key made the first's
  std::memcpy(&e[first_key + block_bytes], &e[first_key], 2 * sizeof(int32_t));
  expect_refused(e, "twice");
  e = body;
  const double nan = std::nan("");
  std::memcpy(&e[origin_at], &nan, sizeof(nan));
  expect_refused(e, "origin is not a place");
  e = body;
  const uint64_t huge = 1000;
  std::memcpy(&e[count_at], &huge, sizeof(huge));
  expect_refused(e, "more than its size can hold");
  // Far apart but valid: 900 km between the two blocks.
  e = body;
  put_i32(&e, first_key + block_bytes, 180000);
  const std::string far = Tmp("far.tdmap");
  std::ofstream(far, std::ios::binary) << WithChecksum(e);
  ElevationMap loaded({});
  auto r = LoadSnapshot(far, &loaded, nullptr);
  ASSERT_TRUE(r.ok()) << r.status().message();
  LandingScorer scorer(loaded, {});
  scorer.UpdateAll();  // two small rescorings, not a 180000-block-wide one
  EXPECT_NE(scorer.Quality({180000, 0}), nullptr);
  auto raster = Rasterise(loaded, scorer, {});
  ASSERT_FALSE(raster.ok());
  EXPECT_NE(raster.status().message().find("--resolution"), std::string::npos) << raster.status().message();
  fs::remove(far);
  fs::remove(good);
}

// A save killed part way (SIGKILL of a child process) never corrupts the
// last good snapshot: the new one is written beside it and renamed.
TEST(Snapshot, CrashDuringSaveKeepsTheLastGoodSnapshot) {
  const std::string path = Tmp("crash.tdmap");
  ElevationMap small({});
  ASSERT_TRUE(small.Insert(Surface(0, 0, 10, 10, 0.25, 0.03, 0.0), 0).ok());
  ASSERT_TRUE(SaveSnapshot(path, small, kOrigin).ok());
  const std::string good = Bytes(path);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    MapOptions o;
    o.max_blocks = 200000;
    ElevationMap big(o);
    for (int k = 0; k < 12; ++k) (void)big.Insert(Surface(0, 300.0 * k, 500, 300.0 * k + 300, 1.0, 0.03, 0.0, k), 0);
    (void)SaveSnapshot(path, big, kOrigin);  // ~500 MB: killed long before it is done
    ::_exit(0);
  }
  // Wait (without sleeping) until the child's temporary file is being written, then kill it.
  const std::string tmp = path + ".tmp-" + std::to_string(child);
  for (long spins = 0; spins < 4000000000L; ++spins) {
    std::error_code ec;
    if (fs::exists(tmp, ec) && fs::file_size(tmp, ec) > (1u << 20)) break;
    int status;
    if (::waitpid(child, &status, WNOHANG) == child) break;
  }
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  EXPECT_EQ(Bytes(path), good);
  ElevationMap loaded({});
  EXPECT_TRUE(LoadSnapshot(path, &loaded, &kOrigin).ok());
  EXPECT_EQ(loaded.block_count(), small.block_count());
  fs::remove(path);
  fs::remove(tmp);
}

TEST(Export, GeoTiffHasTheGeoreferenceAndBandsAndAgreesWithGdaldem) {
  ElevationMap map({});
  const double slope = std::tan(2.5 * M_PI / 180);
  auto st = map.Insert(Surface(0, 0, 60, 40, 0.2, 0.002, slope), 0);
  ASSERT_TRUE(st.ok());
  LandingScorer scorer(map, {});
  scorer.Update(*st);
  auto rr = Rasterise(map, scorer, {});
  ASSERT_TRUE(rr.ok()) << rr.status().message();
  const MapRaster& r = *rr;
  const std::string tif = Tmp("map.tif"), png = Tmp("map.png"), ply = Tmp("map.ply"), slope_tif = Tmp("slope.tif");
  const LocalFrame frame(kOrigin);
  ASSERT_TRUE(WriteMapGeoTiff(tif, r, frame).ok());
  ASSERT_TRUE(WriteMapPng(png, r).ok());
  ASSERT_TRUE(WriteMapPly(ply, r).ok());
  GDALAllRegister();
  GDALDataset* ds = static_cast<GDALDataset*>(GDALOpen(tif.c_str(), GA_ReadOnly));
  ASSERT_NE(ds, nullptr);
  EXPECT_EQ(ds->GetRasterCount(), 6);
  EXPECT_EQ(ds->GetRasterXSize(), 240);
  EXPECT_EQ(ds->GetRasterYSize(), 160);
  double gt[6];
  ASSERT_EQ(ds->GetGeoTransform(gt), CE_None);
  EXPECT_DOUBLE_EQ(gt[0], 0.0);
  EXPECT_DOUBLE_EQ(gt[3], 40.0);
  EXPECT_DOUBLE_EQ(gt[1], 0.25);
  EXPECT_NE(std::string(ds->GetProjectionRef()).find("Transverse_Mercator"), std::string::npos);
  float z;
  ASSERT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Read, 120, 80, 1, 1, &z, 1, 1, GDT_Float32, 0, 0), CE_None);
  EXPECT_NEAR(z, 30 + slope * 30.125 + kOrigin.height_m, 0.05);  // pixel (120, 80) centre: x = 30.125, y = 19.875
  int has = 0;
  EXPECT_TRUE(std::isnan(ds->GetRasterBand(1)->GetNoDataValue(&has)));
  EXPECT_TRUE(has);
  GDALClose(ds);
  // gdaldem slope on the elevation band agrees with the map's plane fit.
  const std::string cmd = "gdaldem slope -q -b 1 " + tif + " " + slope_tif;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  GDALDataset* sd = static_cast<GDALDataset*>(GDALOpen(slope_tif.c_str(), GA_ReadOnly));
  ASSERT_NE(sd, nullptr);
  // Median over the site (the 10 m square centred on the block at (30, 20)).
  std::vector<float> win(40 * 40);
  ASSERT_EQ(sd->GetRasterBand(1)->RasterIO(GF_Read, 110, 50, 40, 40, win.data(), 40, 40, GDT_Float32, 0, 0), CE_None);
  GDALClose(sd);
  std::nth_element(win.begin(), win.begin() + win.size() / 2, win.end());
  const float gd = win[win.size() / 2];
  const SiteQuality* q = scorer.Quality(map.KeyOf(30, 20));
  ASSERT_NE(q, nullptr);
  std::printf("slope: map %.3f deg, gdaldem %.3f deg\n", q->slope_deg, gd);
  EXPECT_NEAR(q->slope_deg, gd, 0.5);
  EXPECT_NE(Bytes(ply).find("element vertex 38400"), std::string::npos);
  EXPECT_NE(Bytes(ply).find("property uchar level"), std::string::npos);
  if (!std::getenv("TD_KEEP")) for (const auto& p : {tif, png, ply, slope_tif}) fs::remove(p);
}

// Issue 23: band 1 is the height above the WGS84 ellipsoid, and an
// independent reprojection agrees: gdalwarp takes the GeoTIFF to EPSG:4326,
// and the warped raster sampled at each candidate's lat/lon gives the
// candidate's elevation_m to within 3 x its plane RMS + 2 cm, near the
// origin and 5 km from it (where "ENU up + origin height" was 1.96 m high).
TEST(Export, AReprojectionToWgs84AgreesWithTheCandidatesNearAndFiveKilometresOut) {
  const LocalFrame frame(kOrigin);
  GDALAllRegister();
  for (const Eigen::Vector2d& at : {Eigen::Vector2d(0, 0), Eigen::Vector2d(4900, 1000)}) {
    ElevationMap map({});
    auto st = map.Insert(Surface(at.x(), at.y(), at.x() + 60, at.y() + 40, 0.2, 0.002, 0.0), 0);
    ASSERT_TRUE(st.ok());
    LandingScorer scorer(map, {});
    scorer.Update(*st);
    auto rr = Rasterise(map, scorer, {});
    ASSERT_TRUE(rr.ok()) << rr.status().message();
    const std::string tif = Tmp("far.tif"), warped = Tmp("far_4326.tif");
    ASSERT_TRUE(WriteMapGeoTiff(tif, *rr, frame).ok());
    fs::remove(warped);
    const std::string cmd = "gdalwarp -q -overwrite -t_srs EPSG:4326 -r near " + tif + " " + warped;
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    GDALDataset* ds = static_cast<GDALDataset*>(GDALOpen(warped.c_str(), GA_ReadOnly));
    ASSERT_NE(ds, nullptr);
    double gt[6];
    ASSERT_EQ(ds->GetGeoTransform(gt), CE_None);
    const nlohmann::json cands = nlohmann::json::parse(CandidatesJson(map, scorer, frame));
    ASSERT_GT(cands.size(), 0u);
    int checked = 0;
    double worst = 0;
    for (const auto& c : cands) {
      const double lat = c["lat_deg"], lon = c["lon_deg"], elev = c["elevation_m"], rms = c["plane_rms_m"];
      const int col = static_cast<int>(std::floor((lon - gt[0]) / gt[1])), row = static_cast<int>(std::floor((lat - gt[3]) / gt[5]));
      ASSERT_TRUE(col >= 0 && row >= 0 && col < ds->GetRasterXSize() && row < ds->GetRasterYSize());
      float z = NAN;
      ASSERT_EQ(ds->GetRasterBand(1)->RasterIO(GF_Read, col, row, 1, 1, &z, 1, 1, GDT_Float32, 0, 0), CE_None);
      ASSERT_TRUE(std::isfinite(z));
      worst = std::max(worst, std::abs(z - elev));
      EXPECT_NEAR(z, elev, 3 * rms + 0.02) << "candidate at " << c["east_m"] << ", " << c["north_m"];
      ++checked;
    }
    // Out there the ellipsoid has fallen away below the origin's tangent plane: the same ENU height is higher above it.
    const double d = at.norm();
    const double drop = d * d / (2 * 6371000.0);
    EXPECT_NEAR(cands[0]["elevation_m"].get<double>(), kOrigin.height_m + 30 + drop, 0.05) << "at " << d << " m";
    std::printf("reprojection at %.0f m from the origin: %d candidates, worst |warped - elevation_m| %.4f m (the ellipsoid's drop %.3f m)\n",
                d, checked, worst, drop);
    GDALClose(ds);
    // gdalinfo -stats reads it (and finds band 1's heights).
    const std::string stats = Tmp("stats.txt");
    ASSERT_EQ(std::system(("gdalinfo -stats " + tif + " > " + stats).c_str()), 0);
    EXPECT_NE(Bytes(stats).find("STATISTICS_MAXIMUM"), std::string::npos);
    EXPECT_NE(Bytes(stats).find("ellipsoidal height (WGS84)"), std::string::npos);
    fs::remove(stats);
    fs::remove(tif + ".aux.xml");
    // `export --crs utm`: the same raster in UTM zone 10N (the origin is at 122.25 W), sampled at a candidate.
    const std::string utm = Tmp("far_utm.tif");
    ASSERT_TRUE(WriteMapGeoTiffIn(utm, *rr, frame, "utm").ok());
    GDALDataset* u = static_cast<GDALDataset*>(GDALOpen(utm.c_str(), GA_ReadOnly));
    ASSERT_NE(u, nullptr);
    OGRSpatialReference srs(u->GetProjectionRef());
    ASSERT_NE(srs.GetAuthorityCode(nullptr), nullptr);
    EXPECT_STREQ(srs.GetAuthorityCode(nullptr), "32610");
    EXPECT_STREQ(u->GetRasterBand(1)->GetDescription(), "ellipsoidal height (WGS84) [m]");
    OGRSpatialReference wgs;
    wgs.importFromEPSG(4326);
    wgs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    std::unique_ptr<OGRCoordinateTransformation> to_utm(OGRCreateCoordinateTransformation(&wgs, &srs));
    ASSERT_NE(to_utm, nullptr);
    double ux = cands[0]["lon_deg"], uy = cands[0]["lat_deg"];
    ASSERT_TRUE(to_utm->Transform(1, &ux, &uy));
    double ugt[6];
    ASSERT_EQ(u->GetGeoTransform(ugt), CE_None);
    float zu = NAN;
    ASSERT_EQ(u->GetRasterBand(1)->RasterIO(GF_Read, static_cast<int>((ux - ugt[0]) / ugt[1]), static_cast<int>((uy - ugt[3]) / ugt[5]), 1, 1,
                                            &zu, 1, 1, GDT_Float32, 0, 0),
              CE_None);
    EXPECT_NEAR(zu, cands[0]["elevation_m"].get<double>(), 3 * cands[0]["plane_rms_m"].get<double>() + 0.02);
    GDALClose(u);
    if (!std::getenv("TD_KEEP")) for (const auto& p : {tif, warped, utm}) fs::remove(p);
  }
  EXPECT_FALSE(ResolveCrs("EPSG:999999", frame).ok());
  EXPECT_NE(ResolveCrs("not a crs", frame).status().message().find("--crs 'not a crs'"), std::string::npos);
  EXPECT_EQ(*ResolveCrs("utm", LocalFrame({-33.9, 18.4, 0})), "EPSG:32734");  // Cape Town: 34 S
}

// Issue 23: the map picture a person reads: a small map is enlarged, and it
// has a scale bar (white, bottom left), a north arrow (top right) and a
// legend with the trajectory and the vehicle (bottom right).
TEST(Export, TheMapPictureHasAScaleBarANorthArrowAndALegend) {
  ElevationMap map({});
  auto st = map.Insert(Surface(0, 0, 60, 40, 0.2, 0.002, 0.0), 0);
  ASSERT_TRUE(st.ok());
  LandingScorer scorer(map, {});
  scorer.Update(*st);
  auto rr = Rasterise(map, scorer, {});
  ASSERT_TRUE(rr.ok());
  const std::string png = Tmp("furniture.png");
  ASSERT_TRUE(WriteMapPng(png, *rr, {{5, 5}, {55, 35}}, Eigen::Vector2d(30, 20)).ok());
  const cv::Mat img = cv::imread(png);
  ASSERT_FALSE(img.empty());
  EXPECT_GE(img.cols, 640);  // 240 pixels enlarged 3x
  EXPECT_EQ(img.cols % rr->width, 0);
  auto count = [&](const cv::Rect& roi, const cv::Scalar& lo, const cv::Scalar& hi) {
    cv::Mat m;
    cv::inRange(img(roi), lo, hi, m);
    return cv::countNonZero(m);
  };
  const int w = img.cols, h = img.rows;
  EXPECT_GT(count({0, h * 3 / 4, w / 3, h / 4}, {250, 250, 250}, {255, 255, 255}), 50) << "scale bar";
  EXPECT_GT(count({w * 5 / 6, 0, w / 6, h / 4}, {200, 200, 200}, {255, 255, 255}), 15) << "north arrow";
  EXPECT_GT(count({w / 2, h / 2, w / 2, h / 2}, {240, 240, 0}, {255, 255, 40}), 10) << "the vehicle in the legend (cyan)";
  EXPECT_GT(count({w / 2, h / 2, w / 2, h / 2}, {240, 0, 240}, {255, 40, 255}), 10) << "the landing point in the legend (magenta)";
  if (!std::getenv("TD_KEEP")) fs::remove(png);
}

// Points whose pixel footprint is `footprint_m` (their first level: the finest cell at least that size).
PointBatch SurfaceAt(double x0, double y0, double x1, double y1, double step, float footprint_m, double slope_x) {
  PointBatch b = Surface(x0, y0, x1, y1, step, 0.03, slope_x);
  for (TerrainPoint& p : b.points) p.footprint_m = footprint_m;
  return b;
}

// The fraction of a band's pixels that are known, and its values' set.
struct BandStats {
  double known = 0;
  std::set<float> values;
};
BandStats Stats(const std::vector<float>& band) {
  BandStats s;
  size_t n = 0;
  for (float v : band)
    if (std::isfinite(v)) {
      ++n;
      s.values.insert(v);
    }
  s.known = band.empty() ? 0 : static_cast<double>(n) / band.size();
  return s;
}

// Issue 28: flown high, the map holds its cells in the coarser levels; a
// finest-level export was empty.
TEST(Export, AMapWithCellsOnlyInTheCoarsestLevelExportsAFullElevationBandFromIt) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(SurfaceAt(0, 0, 20, 20, 0.2, 0.8, 0.05), 0).ok());  // 0.8 m footprints: level 2 (1 m) only
  LandingScorer scorer(map, {});
  scorer.UpdateAll();
  auto r = Rasterise(map, scorer, {});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->level, 2) << "the grid is the finest level holding anything";
  EXPECT_DOUBLE_EQ(r->cell_m, 1.0);
  EXPECT_DOUBLE_EQ(Stats(r->elevation).known, 1.0);
  EXPECT_EQ(Stats(r->source_level).values, std::set<float>{2});
  // On the finest grid (--resolution 0.25) every pixel still known, each the 1 m cell it lies in.
  ExportOptions fine;
  fine.resolution_m = 0.25;
  auto f = Rasterise(map, scorer, fine);
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->level, 0);
  EXPECT_DOUBLE_EQ(Stats(f->elevation).known, 1.0);
  EXPECT_EQ(Stats(f->source_level).values, std::set<float>{2});
  const size_t k = static_cast<size_t>(40) * f->width + 50;  // pixel (50, 40): x 12.625, y 9.875
  EXPECT_FLOAT_EQ(f->elevation[k], map.Cell(12.625, 9.875, 2).z);
  EXPECT_FLOAT_EQ(f->variance[k], map.Cell(12.625, 9.875, 2).var);
  // --level 0: exactly that level, which knows nothing.
  ExportOptions l0;
  l0.level = 0;
  auto z = Rasterise(map, scorer, l0);
  ASSERT_TRUE(z.ok());
  EXPECT_DOUBLE_EQ(Stats(z->elevation).known, 0.0);
  EXPECT_TRUE(z->overviews.empty());
  // Both at once, or a level that does not exist: named.
  l0.resolution_m = 1;
  EXPECT_NE(Rasterise(map, scorer, l0).status().message().find("--resolution and --level"), std::string::npos);
  ExportOptions l9;
  l9.level = kLevels;
  EXPECT_NE(Rasterise(map, scorer, l9).status().message().find("--level"), std::string::npos);
}

// Coverage's enclosed share counts a hole inside the known ground against the
// export, and not the part of a scored block the footprint never reached.
TEST(Export, CoverageCountsHolesInsideTheKnownGroundButNotTheFootprintsOutline) {
  MapRaster r;
  r.width = r.height = 40;  // 10 x 10 m at 0.25 m: two blocks a side, all scored
  r.cell_m = 0.25;
  const size_t n = 40 * 40;
  r.score.assign(n, 1.0f);
  r.elevation.assign(n, 5.0f);
  r.source_level.assign(n, 0.0f);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < 40; ++v)
    for (int u = 32; u < 40; ++u) r.elevation[static_cast<size_t>(v) * 40 + u] = nan;  // 2 m the camera never saw
  for (int v = 20; v < 22; ++v)
    for (int u = 10; u < 12; ++u) r.elevation[static_cast<size_t>(v) * 40 + u] = nan;  // a 0.5 m hole in the ground it saw
  const RasterCoverage c = Coverage(r);
  EXPECT_EQ(c.scored, n);
  EXPECT_EQ(c.known, n - 40 * 8 - 4);
  EXPECT_EQ(c.from_level[0], c.known);
  EXPECT_NEAR(c.known_fraction(), 0.798, 1e-3);
  EXPECT_EQ(c.enclosed, c.known + 4) << "the hole is enclosed, the unseen strip is not";
  EXPECT_EQ(c.enclosed_known, c.known);
  // Nothing known: nothing enclosed either.
  std::fill(r.elevation.begin(), r.elevation.end(), nan);
  EXPECT_EQ(Coverage(r).enclosed, 0u);
  EXPECT_EQ(Coverage(MapRaster{}).scored, 0u);
}

TEST(Export, AMixedMapTakesTheFinestKnownLevelPerPixelAndItsOverviewsAreTheCoarseLevels) {
  ElevationMap map({});
  ASSERT_TRUE(map.Insert(SurfaceAt(0, 0, 20, 20, 0.1, 0.1, 0.05), 0).ok());   // fine: every level
  ASSERT_TRUE(map.Insert(SurfaceAt(20, 0, 40, 20, 0.2, 0.8, 0.05), 0).ok());  // coarse: level 2 only
  LandingScorer scorer(map, {});
  scorer.UpdateAll();
  auto r = Rasterise(map, scorer, {});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->level, 0);
  EXPECT_GT(Stats(r->elevation).known, 0.99);
  for (const auto& [x, y, want] : {std::tuple{5.1, 7.3, 0}, std::tuple{30.2, 11.8, 2}}) {
    const size_t k = static_cast<size_t>((r->y_top - y) / r->cell_m) * r->width + static_cast<size_t>((x - r->x0) / r->cell_m);
    EXPECT_EQ(r->source_level[k], want) << x << ", " << y;
    EXPECT_FLOAT_EQ(r->elevation[k], map.Cell(x, y, want).z);
  }
  ASSERT_EQ(r->overviews.size(), 2u);
  const std::string tif = Tmp("mixed.tif");
  const LocalFrame frame(kOrigin);
  ASSERT_TRUE(WriteMapGeoTiff(tif, *r, frame).ok());
  GDALAllRegister();
  GDALDataset* ds = static_cast<GDALDataset*>(GDALOpen(tif.c_str(), GA_ReadOnly));
  ASSERT_NE(ds, nullptr);
  GDALRasterBand* elev = ds->GetRasterBand(1);
  ASSERT_EQ(elev->GetOverviewCount(), 2);
  // Each overview is the map's own level (from the finest known at or above it), cell for cell.
  int compared = 0;
  for (int i = 0; i < 2; ++i) {
    GDALRasterBand* ov = elev->GetOverview(i);
    const int level = i + 1;
    const double cell = map.options().cell_size_m[level];
    ASSERT_EQ(ov->GetXSize(), static_cast<int>(40 / cell));
    std::vector<float> px(static_cast<size_t>(ov->GetXSize()) * ov->GetYSize());
    ASSERT_EQ(ov->RasterIO(GF_Read, 0, 0, ov->GetXSize(), ov->GetYSize(), px.data(), ov->GetXSize(), ov->GetYSize(), GDT_Float32, 0, 0),
              CE_None);
    for (int v = 0; v < ov->GetYSize(); ++v)
      for (int u = 0; u < ov->GetXSize(); ++u) {
        const double x = (u + 0.5) * cell, y = 20 - (v + 0.5) * cell;
        int l = level;
        while (l < kLevels - 1 && !map.Cell(x, y, l).known) ++l;
        const ElevationMap::CellValue c = map.Cell(x, y, l);
        ASSERT_TRUE(c.known) << x << ", " << y;
        // Band 1 is the cell's height above the WGS84 ellipsoid (to float precision).
        EXPECT_NEAR(px[static_cast<size_t>(v) * ov->GetXSize() + u], frame.ToGeodetic({x, y, c.z}).height_m, 2e-5);
        ++compared;
      }
  }
  EXPECT_EQ(compared, 80 * 40 + 40 * 20);
  GDALClose(ds);
  fs::remove(tif);
}

}  // namespace
}  // namespace touchdown::map
