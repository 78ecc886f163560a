#pragma once
// WGS84 <-> local East-North-Up (DESIGN §3). The world frame is ENU in metres
// with its origin at a configured WGS84 point; exports use a transverse
// Mercator CRS centred on the same point (agrees with ENU to millimetres
// over a few km).

#include <memory>
#include <string>

#include <Eigen/Core>

#include "modules/common/status.h"

namespace touchdown {

struct Geodetic {
  double lat_deg = 0;
  double lon_deg = 0;
  double height_m = 0;  // above the WGS84 ellipsoid
};

// Latitude in [-90, 90], longitude in [-180, 180], height finite and within
// [-1000, 100000] m; the message names `what`.
Status ValidateGeodetic(const Geodetic& g, const std::string& what);

class LocalFrame {
 public:
  explicit LocalFrame(const Geodetic& origin);
  const Geodetic& origin() const { return origin_; }

  Eigen::Vector3d ToEnu(const Geodetic& g) const;
  Geodetic ToGeodetic(const Eigen::Vector3d& enu) const;

  // `+proj=tmerc +lat_0=.. +lon_0=.. +k=1 +x_0=0 +y_0=0 +datum=WGS84` as WKT1.
  std::string TmercWkt() const;
  std::string TmercProj4() const;

 private:
  struct Impl;
  Geodetic origin_;
  std::shared_ptr<const Impl> impl_;  // immutable, so copies may share it
};

}  // namespace touchdown
