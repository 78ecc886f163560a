#include "sim/flight_sim.h"

#include <cmath>
#include <cstdio>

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

// The attitude follows the path through the airframe's attitude loop (issue
// 27: the sim camera's IMU reads its rates): around the square's corners the
// bank and pitch never step (at most the 0.3 s lag's share per 20 ms of a
// swing from one limit to the other, +-25 degrees of bank), the heading
// turns at most 60 deg/s, the turns are still banked, and the velocity
// changes no faster than the airframe accelerates.
TEST(FlightModel, TheAttitudeFollowsThePathWithoutSteps) {
  FlightModelOptions o;
  FlightModel m(o, Eigen::Vector3d(0, 0, 50), 0, 0);
  const std::vector<Eigen::Vector3d> v = {{80, 0, 50}, {80, 80, 50}, {0, 80, 50}, {0, 0, 50}};
  size_t i = 0;
  double max_droll = 0, max_dpitch = 0, max_dyaw = 0, max_roll = 0, max_accel = 0;
  double roll = m.roll(), pitch = m.pitch(), yaw = m.yaw();
  Eigen::Vector3d vel = m.velocity();
  for (int step = 0; step < 50 * 200 && i < v.size(); ++step) {  // 200 s in 20-ms steps
    const Eigen::Vector3d past = i == 0 ? Eigen::Vector3d(0, 0, 50) : v[i - 1];
    FlightCommand c = Leg(past, v[i], v[std::min(i + 1, v.size() - 1)], 8);
    c.yaw_rate = 0;  // the packet sets no limit: the airframe's own
    m.SetCommand(c);
    m.Step(0.02);
    if ((m.position() - v[i]).norm() <= 4) ++i;
    max_droll = std::max(max_droll, std::abs(m.roll() - roll));
    max_dpitch = std::max(max_dpitch, std::abs(m.pitch() - pitch));
    max_dyaw = std::max(max_dyaw, std::abs(std::remainder(m.yaw() - yaw, 2 * M_PI)));
    max_roll = std::max(max_roll, std::abs(m.roll()));
    max_accel = std::max(max_accel, (m.velocity() - vel).norm() / 0.02);
    vel = m.velocity();
    roll = m.roll();
    pitch = m.pitch();
    yaw = m.yaw();
  }
  ASSERT_EQ(i, v.size()) << "stuck before vertex " << i;
  const double step_share = 1 - std::exp(-0.02 / o.attitude_time_constant_s);
  EXPECT_LE(max_droll, step_share * 2 * o.max_bank_deg * M_PI / 180 + 1e-9);
  EXPECT_LE(max_dpitch, step_share * 2 * std::atan(o.max_accel_mps2 / 9.81) + 1e-9);
  EXPECT_LE(max_dyaw, o.max_yaw_rate_dps * M_PI / 180 * 0.02 + 1e-9);
  EXPECT_GT(max_roll, 5 * M_PI / 180);  // it does bank into the turns
  // The velocity never steps either: speed and climb change at <= max_accel
  // each, the direction at <= g tan(max bank).
  const double g_tan = 9.81 * std::tan(o.max_bank_deg * M_PI / 180);
  EXPECT_LE(max_accel, std::sqrt(2 * o.max_accel_mps2 * o.max_accel_mps2 + g_tan * g_tan) + 1e-6);
  // Below 1 m/s the model takes a new direction at once (no bank to turn),
  // but not a new velocity: sent back the way it came at 0.9 m/s.
  FlightModel slow(o, Eigen::Vector3d(0, 0, 50), 0, 0);
  double slow_accel = 0;
  Eigen::Vector3d slow_v = slow.velocity();
  for (int step = 0; step < 500; ++step) {
    const double east = step < 250 ? 100 : -100;
    slow.SetCommand(Leg(Eigen::Vector3d(0, 0, 50), Eigen::Vector3d(east, 0, 50), Eigen::Vector3d(east, 0, 50), 0.9));
    slow.Step(0.02);
    slow_accel = std::max(slow_accel, (slow.velocity() - slow_v).norm() / 0.02);
    slow_v = slow.velocity();
  }
  EXPECT_LT(slow.velocity().x(), -0.5);  // it did turn back
  EXPECT_LE(slow_accel, o.max_accel_mps2 + 1e-6);
  std::printf("attitude steps per 20 ms: roll %.3f, pitch %.3f, heading %.3f deg; largest bank %.1f deg, acceleration %.2f m/s^2\n",
              max_droll * 180 / M_PI, max_dpitch * 180 / M_PI, max_dyaw * 180 / M_PI, max_roll * 180 / M_PI, max_accel);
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
  o = FlightSimOptions{};
  o.model.attitude_time_constant_s = std::nan("");
  EXPECT_NE(o.Validate().message().find("attitude_time_constant_s"), std::string::npos);
  o = FlightSimOptions{};
  o.model.max_yaw_rate_dps = 0;
  EXPECT_NE(o.Validate().message().find("max_yaw_rate_dps"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
