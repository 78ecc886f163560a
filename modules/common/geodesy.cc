#include "modules/common/geodesy.h"

#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>
#include <iomanip>
#include <sstream>

namespace touchdown {

struct LocalFrame::Impl {
  explicit Impl(const Geodetic& o) : cartesian(o.lat_deg, o.lon_deg, o.height_m) {}
  GeographicLib::LocalCartesian cartesian;
};

Status ValidateGeodetic(const Geodetic& g, const std::string& what) {
  std::ostringstream err;
  if (!std::isfinite(g.lat_deg) || g.lat_deg < -90 || g.lat_deg > 90) {
    err << what << ".lat_deg must be in [-90, 90], got " << g.lat_deg;
  } else if (!std::isfinite(g.lon_deg) || g.lon_deg < -180 || g.lon_deg > 180) {
    err << what << ".lon_deg must be in [-180, 180], got " << g.lon_deg;
  } else if (!std::isfinite(g.height_m) || g.height_m < -1000 || g.height_m > 100000) {
    err << what << ".height_m must be in [-1000, 100000], got " << g.height_m;
  }
  return err.str().empty() ? Status::Ok() : Status::Error(err.str());
}

LocalFrame::LocalFrame(const Geodetic& origin)
    : origin_(origin), impl_(std::make_shared<const Impl>(origin)) {}

Eigen::Vector3d LocalFrame::ToEnu(const Geodetic& g) const {
  Eigen::Vector3d e;
  impl_->cartesian.Forward(g.lat_deg, g.lon_deg, g.height_m, e.x(), e.y(), e.z());
  return e;
}

Geodetic LocalFrame::ToGeodetic(const Eigen::Vector3d& e) const {
  Geodetic g;
  impl_->cartesian.Reverse(e.x(), e.y(), e.z(), g.lat_deg, g.lon_deg, g.height_m);
  return g;
}

std::string LocalFrame::TmercWkt() const {
  std::ostringstream w;
  w << std::setprecision(15);
  w << "PROJCS[\"touchdown local tmerc\","
       "GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563,"
       "AUTHORITY[\"EPSG\",\"7030\"]],AUTHORITY[\"EPSG\",\"6326\"]],"
       "PRIMEM[\"Greenwich\",0,AUTHORITY[\"EPSG\",\"8901\"]],"
       "UNIT[\"degree\",0.0174532925199433,AUTHORITY[\"EPSG\",\"9122\"]],"
       "AUTHORITY[\"EPSG\",\"4326\"]],"
       "PROJECTION[\"Transverse_Mercator\"],"
    << "PARAMETER[\"latitude_of_origin\"," << origin_.lat_deg << "],"
    << "PARAMETER[\"central_meridian\"," << origin_.lon_deg << "],"
    << "PARAMETER[\"scale_factor\",1],PARAMETER[\"false_easting\",0],"
       "PARAMETER[\"false_northing\",0],UNIT[\"metre\",1,AUTHORITY[\"EPSG\",\"9001\"]],"
       "AXIS[\"Easting\",EAST],AXIS[\"Northing\",NORTH]]";
  return w.str();
}

std::string LocalFrame::TmercProj4() const {
  std::ostringstream p;
  p << std::setprecision(15) << "+proj=tmerc +lat_0=" << origin_.lat_deg
    << " +lon_0=" << origin_.lon_deg << " +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs";
  return p.str();
}

}  // namespace touchdown
