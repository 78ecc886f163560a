#include "sim/world.h"

#include <gtest/gtest.h>

#include "sim/safe_mask.h"

namespace touchdown::sim {
namespace {

WorldOptions Small() {
  WorldOptions o;
  o.size_east_m = o.size_north_m = 400;
  o.target.enabled = true;
  o.target.east_m = 20;
  o.target.north_m = -30;
  return o;
}

TEST(World, IsDeterministicForASeed) {
  auto a = World::Build(Small()), b = World::Build(Small());
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ((*a)->heights().values, (*b)->heights().values);
  EXPECT_EQ((*a)->appearance_mips()[0].values, (*b)->appearance_mips()[0].values);
  WorldOptions other = Small();
  other.seed = 2;
  auto c = World::Build(other);
  ASSERT_TRUE(c.ok());
  EXPECT_NE((*a)->heights().values, (*c)->heights().values);
}

TEST(World, ClearPlateausAndTargetSiteAreSafeAndObstaclesStandOut) {
  auto w = World::Build(Small());
  ASSERT_TRUE(w.ok()) << w.status().message();
  const World& world = **w;
  ASSERT_FALSE(world.plateaus().empty());
  int clear = 0;
  for (const Plateau& p : world.plateaus()) {
    if (!p.clear || p.radius < 8) continue;
    const SiteStats s = EvaluateSite(world.heights(), p.x, p.y, 5.0);
    EXPECT_LT(s.slope_deg, 1.0) << "plateau at " << p.x << "," << p.y;
    EXPECT_LT(s.rms_m, 0.05);
    EXPECT_LT(s.max_residual_m, 0.3);
    ++clear;
  }
  EXPECT_GT(clear, 0);
  const SiteStats t = EvaluateSite(world.heights(), 20, -30, 5.0);
  EXPECT_LT(t.slope_deg, 1.0);  // the target lies on a flat site
  int buildings = 0;
  for (const Obstacle& o : world.obstacles()) {
    if (o.kind != Obstacle::Kind::kBuilding) continue;
    EXPECT_NEAR(world.HeightAt(o.x, o.y), o.base_z + o.height, 1e-3);
    ++buildings;
  }
  EXPECT_GT(buildings, 0);
  // The target is painted: black and white squares near its centre.
  float lo = 1, hi = 0;
  for (double dx = -2.5; dx <= 2.5; dx += 0.5)
    for (double dy = -2.5; dy <= 2.5; dy += 0.5) {
      const float a = world.Appearance(20 + dx, -30 + dy, 0.25);
      lo = std::min(lo, a);
      hi = std::max(hi, a);
    }
  EXPECT_LT(lo, 0.15);
  EXPECT_GT(hi, 0.8);
}

TEST(World, AppearanceIsFilteredByFootprint) {
  auto w = World::Build(Small());
  ASSERT_TRUE(w.ok());
  // A wide footprint averages: variance over samples shrinks.
  auto variance = [&](double footprint) {
    double s = 0, ss = 0;
    int n = 0;
    for (double x = -50; x < 50; x += 0.37)
      for (double y = -50; y < -40; y += 0.41) {
        const double a = (*w)->Appearance(x, y, footprint);
        s += a;
        ss += a * a;
        ++n;
      }
    return ss / n - (s / n) * (s / n);
  };
  EXPECT_LT(variance(8.0), 0.7 * variance(0.25));
}

TEST(WorldOptions, ValidationNamesTheKey) {
  EXPECT_TRUE(Small().Validate().ok());
  WorldOptions o = Small();
  o.resolution_m = 0;
  EXPECT_NE(o.Validate().message().find("terrain.resolution_m"), std::string::npos);
  o = Small();
  o.size_east_m = 1;
  EXPECT_NE(o.Validate().message().find("terrain.size_m[0]"), std::string::npos);
  o = Small();
  o.origin.lat_deg = 95;
  EXPECT_NE(o.Validate().message().find("origin.lat_deg"), std::string::npos);
  o = Small();
  o.procedural.plateau_radius_max_m = 1;
  EXPECT_NE(o.Validate().message().find("plateau_radius"), std::string::npos);
  o = Small();
  o.obstacles.rocks = -1;
  EXPECT_NE(o.Validate().message().find("obstacles.rocks"), std::string::npos);
  o = Small();
  o.appearance.sun_elevation_deg = 0;
  EXPECT_NE(o.Validate().message().find("appearance.sun_elevation_deg"), std::string::npos);
  o = Small();
  o.target.square_m = 0;
  EXPECT_NE(o.Validate().message().find("target.square_m"), std::string::npos);
  o = Small();
  o.target.east_m = 500;
  EXPECT_NE(o.Validate().message().find("outside the world"), std::string::npos);
  o = Small();
  o.size_east_m = o.size_north_m = 50000;
  o.resolution_m = 0.05;
  EXPECT_NE(o.Validate().message().find("posts"), std::string::npos);
}

TEST(World, OrthoImageThatDoesNotExistIsNamed) {
  WorldOptions o = Small();
  o.appearance.ortho_path = "/nonexistent/ortho.tif";
  auto w = World::Build(o);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("/nonexistent/ortho.tif"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
