#include "map/export.h"

#include <gdal_priv.h>
#include <gdal_utils.h>
#include <ogr_spatialref.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace touchdown::map {

Status ExportOptions::Validate() const {
  if (!(resolution_m >= 0 && resolution_m <= 100)) return Status::Error("--resolution must be in [0, 100] m" + Got(resolution_m));
  if (level < -1 || level >= kLevels) {
    return Status::Error("--level must be in [0, " + std::to_string(kLevels - 1) + "] (or unset: every level)" + Got(level));
  }
  if (level >= 0 && resolution_m > 0) return Status::Error("--resolution and --level: give one or the other");
  if (!(max_pixels >= 1 && max_pixels <= 1e10)) return Status::Error("export max_pixels must be in [1, 1e10]" + Got(max_pixels));
  return Status::Ok();
}

namespace {

// The blocks' key extent.
struct KeyBox {
  int kx0, kx1, ky0, ky1;
};

// `r` on level `grid`'s cells over `box`: each pixel from the finest level
// in [grid, last] whose cell there is known (its value, not interpolated).
void Fill(const ElevationMap& map, const LandingScorer& scorer, const std::vector<const Block*>& blocks, const KeyBox& box, int grid,
          int last, MapRaster* r) {
  const auto& mo = map.options();
  r->level = grid;
  r->cell_m = mo.cell_size_m[grid];
  r->block_m = mo.block_size_m;
  const int n = static_cast<int>(std::lround(mo.block_size_m / r->cell_m));
  r->width = (box.kx1 - box.kx0 + 1) * n;
  r->height = (box.ky1 - box.ky0 + 1) * n;
  r->x0 = box.kx0 * mo.block_size_m;
  r->y_top = (box.ky1 + 1) * mo.block_size_m;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const size_t cells = static_cast<size_t>(r->width) * r->height;
  for (auto* band : {&r->elevation, &r->variance, &r->appearance, &r->score, &r->source_level}) band->assign(cells, nan);
  r->candidate.assign(cells, 0.0f);
  int ratio[kLevels];
  for (int l = grid; l <= last; ++l) ratio[l] = static_cast<int>(std::lround(mo.cell_size_m[l] / r->cell_m));
  const float w_min = map.min_known_weight();
  for (const Block* b : blocks) {
    const SiteQuality* q = scorer.Quality(b->key);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int col = (b->key.x - box.kx0) * n + i;
        const int row = (box.ky1 - b->key.y) * n + (n - 1 - j);
        const size_t k = static_cast<size_t>(row) * r->width + col;
        if (q) {
          r->score[k] = static_cast<float>(q->score);
          r->candidate[k] = q->candidate ? 1.0f : 0.0f;
        }
        for (int l = grid; l <= last; ++l) {
          const Level& L = b->levels[l];
          const MapCell& cell = L.cells[static_cast<size_t>(j / ratio[l]) * L.n + i / ratio[l]];
          if (cell.w < w_min) continue;
          r->elevation[k] = cell.z;
          r->variance[k] = 1.0f / cell.w;
          r->appearance[k] = cell.a;
          r->source_level[k] = static_cast<float>(l);
          break;
        }
      }
  }
}

// The finest level with a known cell in any block (0 when none is).
int FinestKnownLevel(const ElevationMap& map, const std::vector<const Block*>& blocks) {
  const float w_min = map.min_known_weight();
  for (int l = 0; l < kLevels; ++l)
    for (const Block* b : blocks)
      for (const MapCell& c : b->levels[l].cells)
        if (c.w >= w_min) return l;
  return 0;
}

}  // namespace

StatusOr<MapRaster> Rasterise(const ElevationMap& map, const LandingScorer& scorer, const ExportOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  MapRaster r;
  const auto& mo = map.options();
  const auto blocks = map.Blocks();
  int grid = 0, last = kLevels - 1;
  if (o.level >= 0) {
    grid = last = o.level;
  } else if (o.resolution_m > 0) {
    for (int l = 0; l < kLevels; ++l)
      if (mo.cell_size_m[l] <= o.resolution_m + 1e-9) grid = l;
  } else {
    grid = FinestKnownLevel(map, blocks);
  }
  r.level = grid;
  r.cell_m = mo.cell_size_m[grid];
  r.block_m = mo.block_size_m;
  for (const auto& c : scorer.Candidates()) r.candidates.push_back(map.BlockCentre(c.key));
  if (blocks.empty()) return r;
  KeyBox box{blocks[0]->key.x, blocks[0]->key.x, blocks[0]->key.y, blocks[0]->key.y};
  for (const Block* b : blocks) {
    box.kx0 = std::min(box.kx0, b->key.x); box.kx1 = std::max(box.kx1, b->key.x);
    box.ky0 = std::min(box.ky0, b->key.y); box.ky1 = std::max(box.ky1, b->key.y);
  }
  const int n = static_cast<int>(std::lround(mo.block_size_m / r.cell_m));
  const double w_px = (static_cast<double>(box.kx1) - box.kx0 + 1) * n, h_px = (static_cast<double>(box.ky1) - box.ky0 + 1) * n;
  if (w_px * h_px > o.max_pixels) {
    char msg[256];
    std::snprintf(msg, sizeof(msg),
                  "the map spans %.0f x %.0f m (%zu blocks): %.0f x %.0f pixels at %.2f m is more than the export's %.0f; "
                  "export coarser (--resolution) or a part of it",
                  w_px * r.cell_m, h_px * r.cell_m, blocks.size(), w_px, h_px, r.cell_m, o.max_pixels);
    return Status::Error(msg);
  }
  Fill(map, scorer, blocks, box, grid, last, &r);
  if (o.overviews && o.level < 0) {
    for (int l = grid + 1; l < kLevels; ++l) {
      MapRaster ov;
      Fill(map, scorer, blocks, box, l, last, &ov);
      r.overviews.push_back(std::move(ov));
    }
  }
  return r;
}

RasterCoverage Coverage(const MapRaster& r, double enclosure_m) {
  RasterCoverage c;
  if (r.width <= 0 || r.height <= 0) return c;
  cv::Mat known(r.height, r.width, CV_8U, cv::Scalar(0));
  for (size_t k = 0; k < r.score.size(); ++k) {
    if (!std::isfinite(r.score[k])) continue;
    ++c.scored;
    if (!std::isfinite(r.elevation[k])) continue;
    ++c.known;
    ++c.from_level[static_cast<size_t>(r.source_level[k])];
    known.data[k] = 1;
  }
  // Closing = dilate then erode; outside the raster counts as unknown, so
  // the closing never grows past the known ground's outline.
  const int d = std::max(1, 2 * static_cast<int>(std::lround(0.5 * enclosure_m / r.cell_m)) + 1);
  cv::Mat closed;
  cv::morphologyEx(known, closed, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {d, d}), {-1, -1}, 1,
                   cv::BORDER_CONSTANT, cv::Scalar(0));
  for (size_t k = 0; k < r.score.size(); ++k) {
    if (!(closed.data[k] || known.data[k]) || !std::isfinite(r.score[k])) continue;
    ++c.enclosed;
    c.enclosed_known += known.data[k];
  }
  return c;
}

namespace {

// Band 1's heights: ellipsoidal (WGS84), from the map's local ENU through the
// local frame (GeographicLib). Below the tangent plane at the origin the
// ellipsoid falls away as d^2 / 2R (0.08 m at 1 km, 1.96 m at 5 km), so "ENU
// up + origin height" is not a height. The drop is smooth: it is computed
// exactly every kNode pixels and interpolated bilinearly between (its
// curvature over 16 cells is far below a millimetre); its dependence on the
// height itself (z d / R tilt of the local vertical) is under a millimetre
// for z < 1 km within 10 km.
std::vector<float> EllipsoidalHeights(const MapRaster& m, const LocalFrame& frame) {
  constexpr int kNode = 16;
  const int nx = (m.width + kNode - 1) / kNode + 1, ny = (m.height + kNode - 1) / kNode + 1;
  const double h0 = frame.origin().height_m;
  std::vector<double> drop(static_cast<size_t>(nx) * ny);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const double x = m.x0 + (i * kNode + 0.5) * m.cell_m, y = m.y_top - (j * kNode + 0.5) * m.cell_m;
      drop[static_cast<size_t>(j) * nx + i] = frame.ToGeodetic({x, y, 0.0}).height_m - h0;
    }
  std::vector<float> out(m.elevation.size());
  for (int y = 0; y < m.height; ++y) {
    const int j = y / kNode;
    const double fy = static_cast<double>(y - j * kNode) / kNode;
    for (int x = 0; x < m.width; ++x) {
      const size_t k = static_cast<size_t>(y) * m.width + x;
      if (!std::isfinite(m.elevation[k])) {
        out[k] = m.elevation[k];
        continue;
      }
      const int i = x / kNode;
      const double fx = static_cast<double>(x - i * kNode) / kNode;
      const double* d0 = &drop[static_cast<size_t>(j) * nx + i];
      const double* d1 = d0 + nx;
      const double d = (1 - fy) * ((1 - fx) * d0[0] + fx * d0[1]) + fy * ((1 - fx) * d1[0] + fx * d1[1]);
      out[k] = static_cast<float>(h0 + m.elevation[k] + d);
    }
  }
  return out;
}

}  // namespace

Status WriteMapGeoTiff(const std::string& path, const MapRaster& r, const LocalFrame& frame) {
  if (r.width == 0) return Status::Error(path + ": the map is empty");
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
  char** opts = nullptr;
  opts = CSLSetNameValue(opts, "COMPRESS", "DEFLATE");
  opts = CSLSetNameValue(opts, "TILED", "YES");
  opts = CSLSetNameValue(opts, "PREDICTOR", "3");
  const std::string tmp = path + ".tmp.tif";
  constexpr int kBands = 6;
  GDALDataset* ds = GetGDALDriverManager()->GetDriverByName("GTiff")->Create(tmp.c_str(), r.width, r.height, kBands, GDT_Float32, opts);
  CSLDestroy(opts);
  if (!ds) return Status::Error(path + ": cannot create GeoTIFF");
  double gt[6] = {r.x0, r.cell_m, 0, r.y_top, 0, -r.cell_m};
  ds->SetGeoTransform(gt);
  ds->SetProjection(frame.TmercWkt().c_str());
  const char* names[kBands] = {"ellipsoidal height (WGS84) [m]", "variance [m^2]", "appearance", "landing score", "candidate", "level"};
  ds->SetMetadataItem("TOUCHDOWN_ELEVATION", "band 1: height above the WGS84 ellipsoid (not above the geoid), from the map's local ENU frame");
  ds->SetMetadataItem("TOUCHDOWN_ORIGIN", ("lat " + std::to_string(frame.origin().lat_deg) + " lon " + std::to_string(frame.origin().lon_deg) +
                                           " height " + std::to_string(frame.origin().height_m))
                                              .c_str());
  // One raster's bands in order, the elevation as a WGS84 ellipsoidal height.
  auto write = [&](const MapRaster& m, auto band_of) {
    const std::vector<float> elev = EllipsoidalHeights(m, frame);
    const std::vector<float>* bands[kBands] = {&elev, &m.variance, &m.appearance, &m.score, &m.candidate, &m.source_level};
    for (int b = 0; b < kBands; ++b) {
      GDALRasterBand* band = band_of(b + 1);
      if (!band || band->GetXSize() != m.width || band->GetYSize() != m.height) return CE_Failure;
      const CPLErr e = band->RasterIO(GF_Write, 0, 0, m.width, m.height, const_cast<float*>(bands[b]->data()), m.width, m.height,
                                      GDT_Float32, 0, 0);
      if (e != CE_None) return e;
    }
    return CE_None;
  };
  for (int b = 0; b < kBands; ++b) {
    GDALRasterBand* band = ds->GetRasterBand(b + 1);
    band->SetDescription(names[b]);
    if (b != 4) band->SetNoDataValue(std::numeric_limits<double>::quiet_NaN());
    if (b == 0) {
      band->SetUnitType("m");
      band->SetMetadataItem("VERTICAL_DATUM", "WGS84 ellipsoid");
    }
  }
  CPLErr err = write(r, [&](int b) { return ds->GetRasterBand(b); });
  // Overviews: GDAL makes the levels (nearest), then each is overwritten by the map's own coarser level.
  if (err == CE_None && !r.overviews.empty()) {
    std::vector<int> factors;
    for (const MapRaster& ov : r.overviews) factors.push_back(static_cast<int>(std::lround(ov.cell_m / r.cell_m)));
    err = GDALBuildOverviews(GDALDataset::ToHandle(ds), "NEAREST", static_cast<int>(factors.size()), factors.data(), 0, nullptr, nullptr, nullptr);
    for (size_t i = 0; i < r.overviews.size() && err == CE_None; ++i) {
      err = write(r.overviews[i], [&](int b) -> GDALRasterBand* {
        GDALRasterBand* band = ds->GetRasterBand(b);
        for (int k = 0; k < band->GetOverviewCount(); ++k)
          if (band->GetOverview(k)->GetXSize() == r.overviews[i].width) return band->GetOverview(k);
        return nullptr;
      });
    }
  }
  GDALClose(ds);
  if (err != CE_None || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return Status::Error(path + ": cannot write GeoTIFF");
  }
  return Status::Ok();
}

StatusOr<std::string> ResolveCrs(const std::string& crs, const LocalFrame& frame) {
  if (crs == "utm") {
    const Geodetic& o = frame.origin();
    const int zone = std::clamp(static_cast<int>(std::floor((o.lon_deg + 180) / 6)) + 1, 1, 60);
    return "EPSG:" + std::to_string((o.lat_deg >= 0 ? 32600 : 32700) + zone);
  }
  OGRSpatialReference srs;
  if (crs.empty() || srs.SetFromUserInput(crs.c_str()) != OGRERR_NONE) {
    return Status::Error("--crs '" + crs + "' is not a coordinate reference system GDAL knows (e.g. EPSG:32610, or utm)");
  }
  if (!srs.IsProjected() && !srs.IsGeographic()) return Status::Error("--crs '" + crs + "' is neither projected nor geographic");
  return crs;
}

Status WriteMapGeoTiffIn(const std::string& path, const MapRaster& r, const LocalFrame& frame, const std::string& crs) {
  auto target = ResolveCrs(crs, frame);
  if (!target.ok()) return target.status();
  MapRaster flat = r;
  flat.overviews.clear();
  const std::string local = path + ".tmerc.tmp.tif", warped = path + ".warp.tmp.tif";
  TD_RETURN_IF_ERROR(WriteMapGeoTiff(local, flat, frame));
  const char* argv[] = {"-t_srs", target->c_str(), "-r", "near", "-of", "GTiff", "-co", "COMPRESS=DEFLATE", "-co", "TILED=YES", nullptr};
  GDALWarpAppOptions* wo = GDALWarpAppOptionsNew(const_cast<char**>(argv), nullptr);
  GDALDatasetH src = GDALOpen(local.c_str(), GA_ReadOnly);
  int usage_error = 0;
  GDALDatasetH out = src && wo ? GDALWarp(warped.c_str(), nullptr, 1, &src, wo, &usage_error) : nullptr;
  if (wo) GDALWarpAppOptionsFree(wo);
  bool ok = out != nullptr && !usage_error;
  if (ok) {
    // The band names and metadata, as the local raster has them.
    GDALDataset* s = GDALDataset::FromHandle(src);
    GDALDataset* d = GDALDataset::FromHandle(out);
    d->SetMetadata(s->GetMetadata());
    for (int b = 1; b <= d->GetRasterCount() && b <= s->GetRasterCount(); ++b) {
      d->GetRasterBand(b)->SetDescription(s->GetRasterBand(b)->GetDescription());
      d->GetRasterBand(b)->SetMetadata(s->GetRasterBand(b)->GetMetadata());
      d->GetRasterBand(b)->SetUnitType(s->GetRasterBand(b)->GetUnitType());
    }
  }
  if (out) GDALClose(out);
  if (src) GDALClose(src);
  std::remove(local.c_str());
  if (!ok || std::rename(warped.c_str(), path.c_str()) != 0) {
    std::remove(warped.c_str());
    return Status::Error(path + ": cannot warp the GeoTIFF into " + *target);
  }
  return Status::Ok();
}

namespace {

cv::Mat DrawMap(const MapRaster& r, const std::vector<Eigen::Vector2d>& overlay, const std::optional<Eigen::Vector2d>& mark) {
  cv::Mat img(r.height, r.width, CV_8UC3, cv::Scalar(40, 40, 40));
  const double az = 315 * M_PI / 180, el = 45 * M_PI / 180;
  const Eigen::Vector3d sun(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
  auto z = [&](int x, int y) { return r.elevation[static_cast<size_t>(y) * r.width + x]; };
  for (int y = 1; y + 1 < r.height; ++y)
    for (int x = 1; x + 1 < r.width; ++x) {
      const float c = z(x, y);
      if (!std::isfinite(c)) continue;
      float gx = (z(x + 1, y) - z(x - 1, y)) / (2 * r.cell_m), gy = (z(x, y - 1) - z(x, y + 1)) / (2 * r.cell_m);
      if (!std::isfinite(gx)) gx = 0;
      if (!std::isfinite(gy)) gy = 0;
      const double shade = std::max(0.0, Eigen::Vector3d(-gx, -gy, 1).normalized().dot(sun));
      const double a = r.appearance[static_cast<size_t>(y) * r.width + x];
      const int v = static_cast<int>(std::clamp(255.0 * (0.25 + 0.75 * shade) * (0.3 + 0.7 * a / 0.6), 0.0, 255.0));
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(v, v, v);
    }
  auto to_px = [&](const Eigen::Vector2d& p) {
    return cv::Point(static_cast<int>((p.x() - r.x0) / r.cell_m), static_cast<int>((r.y_top - p.y()) / r.cell_m));
  };
  const double half = 0.5 * r.block_m;
  // A small map is enlarged (whole pixels, nearest) so that its furniture can be read.
  const int up = std::max(1, static_cast<int>(std::ceil(640.0 / std::max(1, img.cols))));
  if (up > 1) cv::resize(img, img, {}, up, up, cv::INTER_NEAREST);
  auto at = [&](const Eigen::Vector2d& p) { return cv::Point(to_px(p).x * up + up / 2, to_px(p).y * up + up / 2); };
  const double f = std::clamp(std::sqrt(static_cast<double>(img.cols) * img.rows) / 1000.0, 0.6, 3.0);  // furniture scale
  const int thick = std::max(1, static_cast<int>(std::lround(2 * f)));
  const cv::Scalar traj(0, 220, 255), cand(0, 200, 0), best(0, 0, 255), land(255, 0, 255), vehicle(255, 255, 0);
  for (size_t i = 1; i < overlay.size(); ++i) cv::line(img, at(overlay[i - 1]), at(overlay[i]), traj, thick, cv::LINE_AA);
  for (size_t i = r.candidates.size(); i-- > 0;) {  // the best drawn last, on top
    const Eigen::Vector2d& c = r.candidates[i];
    cv::rectangle(img, at(c + Eigen::Vector2d(-half, half)), at(c + Eigen::Vector2d(half, -half)), i == 0 ? best : cand,
                  i == 0 ? 2 * thick : thick);
  }
  if (mark) {
    cv::circle(img, at(*mark), static_cast<int>(8 * f + 4), land, thick, cv::LINE_AA);
    cv::drawMarker(img, at(*mark), land, cv::MARKER_CROSS, static_cast<int>(20 * f + 6), thick);
  }
  if (!overlay.empty()) cv::drawMarker(img, at(overlay.back()), vehicle, cv::MARKER_TRIANGLE_UP, static_cast<int>(18 * f + 6), thick);
  // Furniture: scale bar (bottom left), north arrow (top right), legend (bottom right).
  const double font = 0.5 * f;
  const cv::Scalar white(255, 255, 255), black(0, 0, 0);
  auto label = [&](const std::string& text, cv::Point p, const cv::Scalar& c) {
    cv::putText(img, text, p, cv::FONT_HERSHEY_SIMPLEX, font, black, thick + 2, cv::LINE_AA);
    cv::putText(img, text, p, cv::FONT_HERSHEY_SIMPLEX, font, c, thick, cv::LINE_AA);
  };
  {
    const double metres_per_px = r.cell_m / up;
    const double want = img.cols / 5.0 * metres_per_px;
    const double mag = std::pow(10.0, std::floor(std::log10(want)));
    double len = mag;
    for (double m : {1.0, 2.0, 5.0})
      if (m * mag <= want) len = m * mag;
    const int px_len = static_cast<int>(std::lround(len / metres_per_px));
    const int x0 = static_cast<int>(20 * f), y0 = img.rows - static_cast<int>(22 * f);
    const int h = std::max(4, static_cast<int>(6 * f));
    cv::rectangle(img, {x0 - 2, y0 - h - 2}, {x0 + px_len + 2, y0 + 2}, black, cv::FILLED);
    cv::rectangle(img, {x0, y0 - h}, {x0 + px_len / 2, y0}, white, cv::FILLED);
    char b[32];
    std::snprintf(b, sizeof b, len >= 1 ? "%.0f m" : "%.2f m", len);
    label(b, {x0, y0 - h - static_cast<int>(8 * f)}, white);
  }
  {
    const int cx = img.cols - static_cast<int>(30 * f), top = static_cast<int>(18 * f), len = static_cast<int>(34 * f);
    cv::arrowedLine(img, {cx, top + len}, {cx, top}, black, thick + 2, cv::LINE_AA, 0, 0.35);
    cv::arrowedLine(img, {cx, top + len}, {cx, top}, white, thick, cv::LINE_AA, 0, 0.35);
    label("N", {cx - static_cast<int>(6 * f), top + len + static_cast<int>(18 * f)}, white);
  }
  {
    struct Entry {
      std::string text;
      cv::Scalar colour;
      int kind;  // 0 line, 1 square, 2 ring, 3 triangle
    };
    std::vector<Entry> entries;
    if (!overlay.empty()) entries.push_back({"trajectory", traj, 0});
    if (r.candidates.size() > 1) entries.push_back({"candidate site", cand, 1});
    if (!r.candidates.empty()) entries.push_back({"best site", best, 1});
    if (mark) entries.push_back({"landing point", land, 2});
    if (!overlay.empty()) entries.push_back({"vehicle", vehicle, 3});
    const int row = static_cast<int>(22 * f), w = static_cast<int>(170 * f);
    const int x0 = img.cols - w - static_cast<int>(10 * f), y0 = img.rows - static_cast<int>(entries.size()) * row - static_cast<int>(12 * f);
    if (!entries.empty()) {
      cv::Mat box = img(cv::Rect(cv::Point(std::max(0, x0 - 6), std::max(0, y0 - 6)), cv::Point(img.cols - 4, img.rows - 4)) &
                        cv::Rect(0, 0, img.cols, img.rows));
      box *= 0.35;  // a dark panel under the legend
    }
    for (size_t i = 0; i < entries.size(); ++i) {
      const Entry& e = entries[i];
      const cv::Point c(x0 + static_cast<int>(12 * f), y0 + static_cast<int>(i) * row + row / 2);
      const int s = static_cast<int>(6 * f + 2);
      if (e.kind == 0) cv::line(img, {c.x - 2 * s, c.y}, {c.x + s, c.y}, e.colour, thick, cv::LINE_AA);
      if (e.kind == 1) cv::rectangle(img, {c.x - s, c.y - s}, {c.x + s, c.y + s}, e.colour, thick);
      if (e.kind == 2) cv::circle(img, c, s, e.colour, thick, cv::LINE_AA);
      if (e.kind == 3) cv::drawMarker(img, c, e.colour, cv::MARKER_TRIANGLE_UP, 2 * s, thick);
      label(e.text, {c.x + 2 * s, c.y + static_cast<int>(5 * f)}, white);
    }
  }
  return img;
}

}  // namespace

std::vector<uint8_t> MapPngBytes(const MapRaster& r, const std::vector<Eigen::Vector2d>& overlay) {
  std::vector<uint8_t> out;
  if (r.width == 0) return out;
  cv::imencode(".png", DrawMap(r, overlay, std::nullopt), out);
  return out;
}

Status WriteMapPng(const std::string& path, const MapRaster& r, const std::vector<Eigen::Vector2d>& overlay,
                   const std::optional<Eigen::Vector2d>& mark) {
  if (r.width == 0) return Status::Error(path + ": the map is empty");
  const cv::Mat img = DrawMap(r, overlay, mark);
  if (!cv::imwrite(path, img)) return Status::Error(path + ": cannot write PNG");
  return Status::Ok();
}

Status WriteMapPly(const std::string& path, const MapRaster& r) {
  size_t n = 0;
  for (float e : r.elevation) n += std::isfinite(e);
  std::ofstream out(path);
  out << "ply\nformat ascii 1.0\ncomment touchdown map, ENU metres; level: the map level each vertex came from (0 = finest)\nelement vertex "
      << n << "\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue"
      << "\nproperty uchar level\nend_header\n";
  for (int y = 0; y < r.height; ++y)
    for (int x = 0; x < r.width; ++x) {
      const size_t k = static_cast<size_t>(y) * r.width + x;
      if (!std::isfinite(r.elevation[k])) continue;
      const int g = static_cast<int>(std::clamp(255.0f * r.appearance[k], 0.0f, 255.0f));
      // Millimetres at any distance (the default 6 significant digits were centimetres beyond 1 km).
      out << std::fixed << std::setprecision(3) << r.x0 + (x + 0.5) * r.cell_m << " " << r.y_top - (y + 0.5) * r.cell_m << " " << r.elevation[k] << " " << g
          << " " << g << " " << g << " " << static_cast<int>(r.source_level[k]) << "\n";
    }
  out.close();
  return out ? Status::Ok() : Status::Error(path + ": cannot write PLY");
}

std::string CandidatesJson(const ElevationMap& m, const LandingScorer& scorer, const LocalFrame& frame) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& c : scorer.Candidates()) {
    const SiteQuality* q = scorer.Quality(c.key);
    const Eigen::Vector2d xy = m.BlockCentre(c.key);
    const Geodetic g = frame.ToGeodetic({xy.x(), xy.y(), q->elevation_m});
    nlohmann::json j;
    j["east_m"] = xy.x();
    j["north_m"] = xy.y();
    j["lat_deg"] = g.lat_deg;
    j["lon_deg"] = g.lon_deg;
    j["elevation_m"] = g.height_m;  // above the WGS84 ellipsoid, as the GeoTIFF's band 1
    j["up_m"] = q->elevation_m;      // the map's local ENU up
    j["score"] = q->score;
    j["slope_deg"] = q->slope_deg;
    j["slope_sigma_deg"] = q->slope_sigma_deg;
    j["plane_rms_m"] = q->rms_m;
    j["unknown_fraction"] = q->unknown_fraction;
    j["obstacle_m"] = q->obstacle_m;
    // Resolution (SiteQuality::resolved): whether the cells would show a narrowest obstacle here.
    j["resolved"] = q->resolved;
    j["obstacle_resolved_m"] = q->obstacle_resolved_m;
    j["obstacle_kernel_m"] = q->obstacle_kernel_m;
    j["obstacle_unresolved_fraction"] = q->obstacle_unresolved_fraction;
    j["appearance_mean"] = q->appearance_mean;
    j["edge_cells"] = q->edge_cells;
    j["appearance_var"] = q->appearance_var;
    j["target_quality"] = q->target_quality;
    out.push_back(std::move(j));
  }
  return out.dump();  // NaN and infinities are written as null
}

Status WriteCandidatesJson(const std::string& path, const ElevationMap& m, const LandingScorer& scorer, const LocalFrame& frame) {
  std::ofstream f(path);
  f << CandidatesJson(m, scorer, frame) << "\n";
  f.close();
  if (!f) return Status::Error(path + ": cannot write candidates");
  return Status::Ok();
}

}  // namespace touchdown::map
