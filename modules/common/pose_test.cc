#include "modules/common/pose.h"

#include <random>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

TEST(Rigid3d, CompositionAndInverse) {
  std::mt19937 rng(1);
  const Rigid3d a(RandomRotation(rng), {1, 2, 3}), b(RandomRotation(rng), {-4, 0.5, 9});
  const Eigen::Vector3d x(0.3, -0.7, 2.0);
  EXPECT_TRUE(((a * b) * x).isApprox(a * (b * x), 1e-12));
  EXPECT_TRUE((a.Inverse() * (a * x)).isApprox(x, 1e-12));
  const Rigid3d q = Rigid3d::FromQuaternion(a.quaternion(), a.t);
  EXPECT_TRUE(q.R.isApprox(a.R, 1e-12));
}

TEST(RelativeMotion, MapsReferencePointsIntoCameraI) {
  std::mt19937 rng(2);
  const Rigid3d world_from_ref(RandomRotation(rng), {10, 20, 100});
  const Rigid3d world_from_i(RandomRotation(rng), {14, 18, 101});
  const RelativeMotion m = RelativeMotionBetween(world_from_ref, world_from_i);
  const Eigen::Vector3d x_ref(1, -2, 50);
  const Eigen::Vector3d x_world = world_from_ref * x_ref;
  EXPECT_TRUE((m.R * x_ref + m.T).isApprox(world_from_i.Inverse() * x_world, 1e-12));
}

TEST(Attitude, RollPitchYawRoundTripAndAxes) {
  double r, p, y;
  RollPitchYawFromNedFromBody(NedFromBody(0.1, -0.2, 2.5), &r, &p, &y);
  EXPECT_NEAR(r, 0.1, 1e-12);
  EXPECT_NEAR(p, -0.2, 1e-12);
  EXPECT_NEAR(y, 2.5, 1e-12);
  // Yaw 90 deg: body forward points east; in ENU that is +x.
  const Eigen::Vector3d fwd_enu = EnuFromNed() * NedFromBody(0, 0, M_PI / 2) * Eigen::Vector3d::UnitX();
  EXPECT_TRUE(fwd_enu.isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  // Positive pitch raises the nose: forward gains +up.
  EXPECT_GT((EnuFromNed() * NedFromBody(0, 0.3, 0) * Eigen::Vector3d::UnitX()).z(), 0);
}

TEST(PolarFactor, RecoversRotationFromNoisyMatrix) {
  std::mt19937 rng(3);
  const Eigen::Matrix3d r = RandomRotation(rng);
  Eigen::Matrix3d noisy = 2.5 * r;  // scaled and perturbed
  noisy(0, 1) += 0.01;
  const Eigen::Matrix3d p = PolarFactor(noisy);
  EXPECT_NEAR(p.determinant(), 1.0, 1e-12);
  EXPECT_LT(RotationAngleDeg(p, r), 0.5);
  EXPECT_NEAR(RotationAngleDeg(PolarFactor(-r), r), 180.0, 90.0);  // reflection handled
  EXPECT_NEAR(PolarFactor(-r).determinant(), 1.0, 1e-12);
}

}  // namespace
}  // namespace touchdown
