#pragma once
// GeoTIFF writers for truth products (DESIGN §3 CRS). Grid row 0 is the
// southern edge; GeoTIFF row 0 is the northern edge, so rows are flipped.
// Samples are pixel centres (pixel-is-area, as GDAL).

#include <cstdint>
#include <string>

#include "modules/common/status.h"
#include "sim/grid.h"

namespace touchdown::sim {

// Float32, deflate-compressed and tiled; `offset` is added to every value
// (e.g. the origin height, so the band holds heights rather than ENU z).
Status WriteGeoTiff(const std::string& path, const Grid<float>& grid, const std::string& wkt, double offset = 0,
                    const std::string& description = "");
Status WriteGeoTiff(const std::string& path, const Grid<uint8_t>& grid, const std::string& wkt,
                    const std::string& description = "");

}  // namespace touchdown::sim
