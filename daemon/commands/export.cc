#include "daemon/commands/commands.h"

#include <cmath>
#include <cstdio>

#include "daemon/commands/cli_args.h"
#include "map/elevation_map.h"
#include "map/export.h"
#include "map/landing.h"
#include "map/snapshot.h"

namespace touchdown {
namespace {

struct ExportCommandOptions {
  std::string snapshot, geotiff, png, ply, crs;
  double resolution_m = 0;
  int level = -1;
};

Status RunExport(const ExportCommandOptions& o) {
  map::ElevationMap m({});
  auto snap = map::LoadSnapshot(o.snapshot, &m);
  if (!snap.ok()) return snap.status();
  map::LandingScorer scorer(m, {});
  scorer.UpdateAll();
  map::ExportOptions eo;
  eo.resolution_m = o.resolution_m;
  eo.level = o.level;
  TD_RETURN_IF_ERROR(eo.Validate());
  auto rr = map::Rasterise(m, scorer, eo);
  if (!rr.ok()) return rr.status().WithContext(o.snapshot);
  const map::MapRaster& raster = *rr;
  const LocalFrame frame(snap->origin);
  if (o.crs.empty()) {
    TD_RETURN_IF_ERROR(map::WriteMapGeoTiff(o.geotiff, raster, frame));
  } else {
    auto crs = map::ResolveCrs(o.crs, frame);
    if (!crs.ok()) return crs.status();
    TD_RETURN_IF_ERROR(map::WriteMapGeoTiffIn(o.geotiff, raster, frame, *crs));
    std::printf("%s: warped into %s (nearest neighbour; no overviews)\n", o.geotiff.c_str(), crs->c_str());
  }
  if (!o.png.empty()) TD_RETURN_IF_ERROR(map::WriteMapPng(o.png, raster));
  if (!o.ply.empty()) TD_RETURN_IF_ERROR(map::WriteMapPly(o.ply, raster));
  // What it holds: the grid, how much of the seen footprint has an elevation, and from which levels.
  const map::RasterCoverage cov = map::Coverage(raster);
  std::printf("%s: %d x %d at %.2f m (level %d), elevation in %.1f %% of the scored pixels (from levels 0..%d: ", o.geotiff.c_str(),
              raster.width, raster.height, raster.cell_m, raster.level, 100.0 * cov.known_fraction(), map::kLevels - 1);
  for (int l = 0; l < map::kLevels; ++l) std::printf("%s%.1f %%", l ? ", " : "", cov.known ? 100.0 * cov.from_level[l] / cov.known : 0.0);
  std::printf("), %.1f %% of the ground it encloses, %zu overview%s\n", 100.0 * cov.enclosed_known_fraction(), raster.overviews.size(),
              raster.overviews.size() == 1 ? "" : "s");
  return Status::Ok();
}

}  // namespace

int ExportCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"geotiff", true}, {"png", true}, {"ply", true}, {"resolution", true}, {"level", true}, {"crs", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1 || !args.Has("geotiff")) return UsageError("export needs MAP.tdmap --geotiff OUT.tif");
  ExportCommandOptions o;
  o.snapshot = args.positional()[0];
  o.geotiff = args.Str("geotiff");
  o.png = args.Str("png");
  o.ply = args.Str("ply");
  o.crs = args.Str("crs");
  if (args.Has("crs") && o.crs.empty()) return UsageError("--crs needs a CRS (EPSG:N or utm)");
  if (!args.Num("resolution", &o.resolution_m)) return UsageError(args.error());
  double level = -1;
  if (!args.Num("level", &level)) return UsageError(args.error());
  if (level != std::floor(level) || std::abs(level) > 1000) return UsageError("--level must be a level number (0 = finest)");
  o.level = static_cast<int>(level);
  const Status s = RunExport(o);
  if (!s.ok()) return Fail(s);
  return 0;
}
}  // namespace touchdown
