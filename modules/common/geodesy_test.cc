#include "modules/common/geodesy.h"

#include <ogr_spatialref.h>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

TEST(LocalFrame, RoundTripAndOrigin) {
  const LocalFrame frame({0.3767, 6.6808, 120.0});
  const Eigen::Vector3d o = frame.ToEnu({0.3767, 6.6808, 120.0});
  EXPECT_LT(o.norm(), 1e-6);
  const Eigen::Vector3d p(1234.5, -987.25, 42.0);
  EXPECT_TRUE(frame.ToEnu(frame.ToGeodetic(p)).isApprox(p, 1e-9));
  // 0.001 deg of latitude is ~110.6 m north.
  const Eigen::Vector3d n = frame.ToEnu({0.3777, 6.6808, 120.0});
  EXPECT_NEAR(n.y(), 110.57, 0.05);
  EXPECT_NEAR(n.x(), 0.0, 1e-6);
}

// The exported CRS agrees with ENU to millimetres within a few km (DESIGN §3)
// when the origin is near the ellipsoid. (With k = 1 the tmerc grid is on the
// ellipsoid, so an origin h metres up scales ENU by 1 + h/R: 1.6 cm at 2 km
// for h = 50 m.)
TEST(LocalFrame, TmercWktAgreesWithEnu) {
  const LocalFrame frame({37.87, -122.26, 0.0});
  OGRSpatialReference tmerc, wgs84;
  ASSERT_EQ(tmerc.importFromWkt(frame.TmercWkt().c_str()), OGRERR_NONE) << frame.TmercWkt();
  wgs84.SetWellKnownGeogCS("WGS84");
  wgs84.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  tmerc.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  OGRCoordinateTransformation* to_geo = OGRCreateCoordinateTransformation(&tmerc, &wgs84);
  ASSERT_NE(to_geo, nullptr);
  for (double e : {-2000.0, 0.0, 1500.0}) {
    for (double n : {-2000.0, 300.0, 2000.0}) {
      double x = e, y = n;
      ASSERT_TRUE(to_geo->Transform(1, &x, &y));
      const Eigen::Vector3d enu = frame.ToEnu({y, x, frame.ToGeodetic({e, n, 0}).height_m});
      EXPECT_NEAR(enu.x(), e, 0.005) << e << "," << n;
      EXPECT_NEAR(enu.y(), n, 0.005) << e << "," << n;
    }
  }
  OGRCoordinateTransformation::DestroyCT(to_geo);
}

TEST(ValidateGeodetic, NamesTheField) {
  EXPECT_TRUE(ValidateGeodetic({1, 2, 3}, "origin").ok());
  EXPECT_NE(ValidateGeodetic({91, 2, 3}, "origin").message().find("origin.lat_deg"), std::string::npos);
  EXPECT_NE(ValidateGeodetic({0, 200, 3}, "origin").message().find("origin.lon_deg"), std::string::npos);
  EXPECT_NE(ValidateGeodetic({0, 0, NAN}, "origin").message().find("origin.height_m"), std::string::npos);
}

}  // namespace
}  // namespace touchdown
