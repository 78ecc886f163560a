#pragma once
// Map persistence (DESIGN §7): a versioned binary snapshot with a checksum,
// written atomically (temporary file, fsync, rename, fsync of the folder),
// so a crash during a save never corrupts the last good snapshot. Loading
// validates everything and replaces the map only on success.

#include <string>

#include "map/elevation_map.h"
#include "modules/common/geodesy.h"
#include "modules/common/status.h"

namespace touchdown::map {

// 2: per-cell point and edge counts; 3: per-cell batch counts; 4: per-level
// read-out kernel sums (Level::kernel_w). 2 and 3 still load, their
// kernels unknown (nothing they hold is certified as resolved until new
// points arrive).
constexpr uint32_t kSnapshotVersion = 4;

Status SaveSnapshot(const std::string& path, const ElevationMap& map, const Geodetic& origin);

struct LoadedSnapshot {
  Geodetic origin;
  size_t blocks = 0;
};
// Errors: unreadable, truncated, bad magic, other version, checksum
// mismatch, geometry different from `map`'s options, or (when
// expected_origin is given) another origin. On error `map` is untouched.
StatusOr<LoadedSnapshot> LoadSnapshot(const std::string& path, ElevationMap* map, const Geodetic* expected_origin = nullptr);

}  // namespace touchdown::map
