#include "daemon/commands/commands.h"

#include <cstdio>

#include "daemon/commands/cli_args.h"
#include "map/elevation_map.h"
#include "map/export.h"
#include "map/landing.h"
#include "map/snapshot.h"

namespace touchdown {
namespace {

struct ExportCommandOptions {
  std::string snapshot, geotiff, png, ply;
  double resolution_m = 0;
};

Status RunExport(const ExportCommandOptions& o) {
  map::ElevationMap m({});
  auto snap = map::LoadSnapshot(o.snapshot, &m);
  if (!snap.ok()) return snap.status();
  map::LandingScorer scorer(m, {});
  scorer.UpdateAll();
  map::ExportOptions eo;
  eo.resolution_m = o.resolution_m;
  TD_RETURN_IF_ERROR(eo.Validate());
  auto rr = map::Rasterise(m, scorer, eo);
  if (!rr.ok()) return rr.status().WithContext(o.snapshot);
  const map::MapRaster& raster = *rr;
  const LocalFrame frame(snap->origin);
  TD_RETURN_IF_ERROR(map::WriteMapGeoTiff(o.geotiff, raster, frame));
  if (!o.png.empty()) TD_RETURN_IF_ERROR(map::WriteMapPng(o.png, raster));
  if (!o.ply.empty()) TD_RETURN_IF_ERROR(map::WriteMapPly(o.ply, raster));
  return Status::Ok();
}

}  // namespace

int ExportCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"geotiff", true}, {"png", true}, {"ply", true}, {"resolution", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1 || !args.Has("geotiff")) return UsageError("export needs MAP.tdmap --geotiff OUT.tif");
  ExportCommandOptions o;
  o.snapshot = args.positional()[0];
  o.geotiff = args.Str("geotiff");
  o.png = args.Str("png");
  o.ply = args.Str("ply");
  if (!args.Num("resolution", &o.resolution_m)) return UsageError(args.error());
  const Status s = RunExport(o);
  if (!s.ok()) return Fail(s);
  std::printf("wrote %s\n", o.geotiff.c_str());
  return 0;
}
}  // namespace touchdown
