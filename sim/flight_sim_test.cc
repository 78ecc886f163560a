#include "sim/flight_sim.h"

#include <cmath>

#include <gtest/gtest.h>

namespace touchdown::sim {
namespace {

using link::FlightMode;

FlightCommand Leg(const Eigen::Vector3d& past, const Eigen::Vector3d& cur, const Eigen::Vector3d& next, double v,
                  FlightMode mode = FlightMode::kBoxSearch) {
  FlightCommand c;
  c.mode = mode;
  c.past = past;
  c.current = cur;
  c.next = next;
  c.v_cruise1 = c.v_cruise2 = static_cast<float>(v);
  c.v_vert = 1;
  c.yaw_rate = 0.35f;
  return c;
}

TEST(FlightModel, FliesASquareThroughEveryVertexWithinLimitsAtConstantAltitude) {
  FlightModelOptions o;
  FlightModel m(o, Eigen::Vector3d(0, 0, 50), 0, 0);
  const std::vector<Eigen::Vector3d> v = {{60, 0, 50}, {60, 60, 50}, {0, 60, 50}, {0, 0, 50}};
  size_t i = 0;
  std::vector<double> closest(v.size(), 1e9);
  double max_speed = 0, max_dz = 0, max_yaw_rate = 0;
  for (int step = 0; step < 20 * 200 && i < v.size(); ++step) {  // 200 s at 20 Hz
    const Eigen::Vector3d past = i == 0 ? Eigen::Vector3d(0, 0, 50) : v[i - 1];
    m.SetCommand(Leg(past, v[i], v[std::min(i + 1, v.size() - 1)], 8));
    m.Step(0.05);
    closest[i] = std::min(closest[i], (m.position() - v[i]).norm());
    if (closest[i] <= 4) ++i;  // the planner's waypoint-reached radius
    max_speed = std::max(max_speed, m.velocity().head<2>().norm());
    max_dz = std::max(max_dz, std::abs(m.position().z() - 50));
    max_yaw_rate = std::max(max_yaw_rate, std::abs(m.yaw_rate()));
  }
  ASSERT_EQ(i, v.size()) << "stuck before vertex " << i;
  for (double c : closest) EXPECT_LE(c, 4.0);
  EXPECT_LE(max_speed, 8.0 + 1e-6);
  EXPECT_GT(max_speed, 7.0);  // it does reach cruise speed on the legs
  EXPECT_LT(max_dz, 0.5);
  EXPECT_LE(max_yaw_rate, 0.35 + 1e-6);
}

TEST(FlightModel, CarriesOnTowardsNextWaypointWhenNoNewPacketArrives) {
  FlightModel m(FlightModelOptions{}, Eigen::Vector3d(0, 0, 30), 0, 0);
  m.SetCommand(Leg({0, 0, 30}, {30, 0, 30}, {30, 40, 30}, 6));
  m.Step(40);
  EXPECT_LT((m.position() - Eigen::Vector3d(30, 40, 30)).norm(), 0.5);
}

TEST(FlightModel, LandsOnTheCommandedPointNoFasterThanVvert) {
  FlightModel m(FlightModelOptions{}, Eigen::Vector3d(0, 0, 20), 0, -2.0);
  FlightCommand c = Leg({0, 0, 20}, {3, -2, -2.0}, {3, -2, -2.0}, 0, FlightMode::kLanding);
  c.v_vert = 0.5f;
  m.SetCommand(c);
  double max_vz = 0;
  for (int k = 0; k < 20 * 120 && !m.landed(); ++k) {
    m.Step(0.05);
    max_vz = std::max(max_vz, -m.velocity().z());
  }
  ASSERT_TRUE(m.landed());
  EXPECT_LT((m.position().head<2>() - Eigen::Vector2d(3, -2)).norm(), 0.05);
  EXPECT_DOUBLE_EQ(m.position().z(), -2.0);
  EXPECT_LE(max_vz, 0.5 + 1e-9);
  m.Step(5);  // stays down
  EXPECT_DOUBLE_EQ(m.position().z(), -2.0);
  EXPECT_EQ(m.velocity().norm(), 0.0);
}

TEST(FlightModel, AbortStopsAndHoversWhereItWasReceived) {
  FlightModel m(FlightModelOptions{}, Eigen::Vector3d(0, 0, 40), 0, 0);
  m.SetCommand(Leg({0, 0, 40}, {200, 0, 40}, {200, 0, 40}, 8));
  m.Step(10);
  const Eigen::Vector3d at_abort = m.position();
  FlightCommand a = Leg({0, 0, 40}, {200, 0, 40}, {200, 0, 40}, 8, FlightMode::kAbort);
  m.SetCommand(a);
  m.Step(30);
  EXPECT_LT((m.position() - at_abort).norm(), 0.5);
  EXPECT_LT(m.velocity().norm(), 0.05);
}

TEST(FlightModel, NeverGoesBelowTheGroundOutsideLanding) {
  FlightModel m(FlightModelOptions{}, Eigen::Vector3d(0, 0, 5), 0, 0);
  m.SetCommand(Leg({0, 0, 5}, {0, 0, -50}, {0, 0, -50}, 0, FlightMode::kHold));
  m.Step(60);
  EXPECT_GE(m.position().z(), 0.0);
  EXPECT_FALSE(m.landed());
}

TEST(FlightSimOptions, ValidationNamesTheProblem) {
  FlightSimOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.ground_height_m = o.start.height_m + 10;
  EXPECT_NE(o.Validate().message().find("ground height"), std::string::npos);
  o = FlightSimOptions{};
  o.start.lat_deg = 123;
  EXPECT_FALSE(o.Validate().ok());
  o = FlightSimOptions{};
  o.model.max_bank_deg = 80;
  EXPECT_NE(o.Validate().message().find("max_bank_deg"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
