#include "map/batch_alignment.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace touchdown::map {
namespace {

// Rolling terrain with texture at every scale the 1 m cells see.
double Terrain(double x, double y) { return 0.03 * x - 0.02 * y + 0.4 * std::sin(0.21 * x) * std::cos(0.17 * y) + 0.1 * std::sin(1.3 * x + 0.7 * y); }

// A reference's points over [x0, x0 + side) x [y0, y0 + side) every 0.25 m,
// sigma 2 cm, with a rigid height error: offset + tilt about the square's centre.
PointBatch Batch(double x0, double y0, double side, double offset_m, double tilt_x, double tilt_y, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 0.02);
  PointBatch b;
  b.reference_sequence = seed;
  const double cx = x0 + side / 2, cy = y0 + side / 2;
  for (double y = y0 + 0.125; y < y0 + side; y += 0.25)
    for (double x = x0 + 0.125; x < x0 + side; x += 0.25) {
      TerrainPoint p;
      const double z = Terrain(x, y) + offset_m + tilt_x * (x - cx) + tilt_y * (y - cy) + n(rng);
      p.xyz = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      p.var_z = 0.02f * 0.02f;
      p.footprint_m = 0.25f;
      b.points.push_back(p);
    }
  return b;
}

double MeanAbsError(const PointBatch& b) {
  double s = 0;
  for (const TerrainPoint& p : b.points) s += std::abs(p.xyz.z() - Terrain(p.xyz.x(), p.xyz.y()));
  return s / static_cast<double>(b.points.size());
}

class BatchAlignmentTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(map_.Insert(Batch(0, 0, 40, 0, 0, 0, 1), 0).ok()); }
  ElevationMap map_{MapOptions{}};
  AlignmentOptions o_ = FullShare();
  static AlignmentOptions FullShare() {
    AlignmentOptions o;
    o.share = 1;  // the map taken as right: the corrected batch must fit it
    o.fit_tilt = true;
    return o;
  }
};

TEST_F(BatchAlignmentTest, RecoversAnInjectedOffsetAndTiltAndTheCorrectedBatchFitsTheMap) {
  // Half over the map, half beyond it; 0.3 m high and tilted 0.5 deg (about both axes).
  const double t = std::tan(0.5 * M_PI / 180) / std::sqrt(2.0);
  PointBatch b = Batch(20, 10, 40, 0.3, t, -t, 2);
  const Alignment a = FitAlignment(map_, b, o_);
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned) << a.why;
  EXPECT_GT(a.cells, 300);
  // The correction is about the overlapped points' centroid, not the square's centre: compare the surfaces.
  const Eigen::Vector3d J(1, 40 - a.centre.x(), 30 - a.centre.y());
  EXPECT_NEAR(a.correction.dot(J), 0.3, 0.01);  // at the square's centre
  EXPECT_NEAR(a.correction(1), t, std::tan(0.01 * M_PI / 180));
  EXPECT_NEAR(a.correction(2), -t, std::tan(0.01 * M_PI / 180));
  EXPECT_NEAR(a.tilt_deg(), 0.5, 0.01);
  // Its covariance is honest enough to bound that error, and small.
  EXPECT_LT(std::sqrt(a.covariance(0, 0)), 0.01);
  EXPECT_GT(a.covariance(0, 0), 0);
  EXPECT_GT(MeanAbsError(b), 0.2);
  const float var_before = b.points[0].var_z;
  ApplyAlignment(a, &b);
  EXPECT_LT(MeanAbsError(b), 0.03);  // the points' own noise (mean |n| = 1.6 cm) and little more
  EXPECT_GT(b.points[0].var_z, var_before);  // the correction's variance carried into the points
  for (const TerrainPoint& p : b.points) ASSERT_TRUE(std::isfinite(p.var_z) && p.xyz.allFinite());
}

// The finest level fuses the fine read-out's height (z_fine): the correction
// must move it with xyz.z, or the 0.25 m level keeps every reference's offset
// (steps that read as obstacles, and conflicts that reset cells).
TEST_F(BatchAlignmentTest, TheFineReadOutsHeightMovesWithThePoint) {
  PointBatch b = Batch(20, 10, 40, 0.3, 0, 0, 13);
  for (TerrainPoint& p : b.points) {
    p.z_fine = p.xyz.z() + 0.01f;
    p.var_z_fine = 0.03f * 0.03f;
  }
  const Alignment a = FitAlignment(map_, b, o_);
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned);
  const float fine_var_before = b.points[0].var_z_fine;
  ApplyAlignment(a, &b);
  double fine = 0;
  for (const TerrainPoint& p : b.points) {
    EXPECT_NEAR(p.z_fine - p.xyz.z(), 0.01f, 1e-4);
    fine += p.z_fine - 0.01 - Terrain(p.xyz.x(), p.xyz.y());
  }
  EXPECT_NEAR(fine / static_cast<double>(b.points.size()), 0.0, 0.01);  // the 0.3 m offset gone from the fine heights too
  EXPECT_GT(b.points[0].var_z_fine, fine_var_before);
  // A point without a fine read-out keeps none.
  PointBatch c = Batch(20, 10, 40, 0.3, 0, 0, 14);
  ApplyAlignment(FitAlignment(map_, c, o_), &c);
  for (const TerrainPoint& p : c.points) ASSERT_EQ(p.var_z_fine, 0.0f);
}

TEST_F(BatchAlignmentTest, TheDefaultShareTakesThreeQuartersOfTheDiscrepancy) {
  PointBatch b = Batch(20, 10, 40, 0.4, 0, 0, 12);
  const Alignment a = FitAlignment(map_, b, AlignmentOptions{});
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned);
  EXPECT_NEAR(a.correction(0), 0.4, 0.01);  // the discrepancy, whole
  ApplyAlignment(a, &b);
  double mean = 0;
  for (const TerrainPoint& p : b.points) mean += p.xyz.z() - Terrain(p.xyz.x(), p.xyz.y());
  EXPECT_NEAR(mean / static_cast<double>(b.points.size()), 0.1, 0.01);  // 3/4 of it removed
}

// By default only the offset is applied: the mean discrepancy over the
// overlap, not a plane extrapolated beyond it. The tilt is still fitted, and
// reported and judged.
TEST_F(BatchAlignmentTest, ByDefaultTheOffsetOverTheOverlapIsAppliedAndTheTiltOnlyJudged) {
  AlignmentOptions o;
  o.share = 1;
  const double t = std::tan(0.3 * M_PI / 180);
  // Overlaps the map over x in [20, 40): the batch's error there averages offset + t (30 - 40) = 0.25 - 10 t.
  PointBatch b = Batch(20, 10, 40, 0.25, t, 0, 15);
  const Alignment a = FitAlignment(map_, b, o);
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned) << a.why;
  EXPECT_NEAR(a.correction(0), 0.25 - 10 * t, 0.01);
  EXPECT_EQ(a.correction(1), 0.0);
  EXPECT_EQ(a.correction(2), 0.0);
  EXPECT_NEAR(a.tilt_deg(), 0.3, 0.01);  // found all the same
  EXPECT_EQ(a.covariance(1, 1), 0.0);    // nothing is claimed about a tilt not applied
  const float var_before = b.points[0].var_z;
  ApplyAlignment(a, &b);
  // Over the overlap the batch now fits the map on average.
  double mean = 0;
  int n = 0;
  for (const TerrainPoint& p : b.points)
    if (p.xyz.x() < 40 && p.xyz.y() < 40) {
      mean += p.xyz.z() - Terrain(p.xyz.x(), p.xyz.y());
      ++n;
    }
  EXPECT_NEAR(mean / n, 0.0, 0.01);
  EXPECT_GT(b.points[0].var_z, var_before);
  // A strongly tilted batch is still refused, by its tilt.
  const Alignment tilted = FitAlignment(map_, Batch(10, 10, 40, 0, std::tan(4.0 * M_PI / 180), 0, 16), o);
  EXPECT_EQ(tilted.outcome, Alignment::Outcome::kRefused);
  EXPECT_NE(tilted.why.find("tilt"), std::string::npos) << tilted.why;
}

TEST_F(BatchAlignmentTest, LeavesAConsistentBatchWhereItIs) {
  PointBatch b = Batch(15, 15, 40, 0, 0, 0, 3);
  const Alignment a = FitAlignment(map_, b, o_);
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned);
  EXPECT_LT(std::abs(a.correction(0)), 0.003);
  EXPECT_LT(a.tilt_deg(), 0.005);
  const double before = MeanAbsError(b);
  ApplyAlignment(a, &b);
  EXPECT_NEAR(MeanAbsError(b), before, 0.002);
}

TEST_F(BatchAlignmentTest, RefusesABatchFiveMetresOffAndAStronglyTiltedOne) {
  const Alignment high = FitAlignment(map_, Batch(10, 10, 40, 5.0, 0, 0, 4), o_);
  EXPECT_EQ(high.outcome, Alignment::Outcome::kRefused);
  EXPECT_NE(high.why.find("offset"), std::string::npos) << high.why;
  const double t = std::tan(4.0 * M_PI / 180);
  const Alignment tilted = FitAlignment(map_, Batch(10, 10, 40, 0, t, 0, 5), o_);
  EXPECT_EQ(tilted.outcome, Alignment::Outcome::kRefused);
  EXPECT_NE(tilted.why.find("tilt"), std::string::npos) << tilted.why;
  PointBatch b = Batch(10, 10, 40, 5.0, 0, 0, 4);
  const PointBatch copy = b;
  ApplyAlignment(high, &b);  // a refused correction is never applied
  EXPECT_EQ(b.points[7].xyz, copy.points[7].xyz);
}

TEST_F(BatchAlignmentTest, ABatchThatBarelyOverlapsGoesInAsItIs) {
  // One metre of overlap along one edge: fewer cells than min_cells.
  const Alignment a = FitAlignment(map_, Batch(39.5, 0, 20, 0.5, 0, 0, 6), o_);
  EXPECT_EQ(a.outcome, Alignment::Outcome::kTooLittleOverlap);
  EXPECT_LT(a.cells, o_.min_cells);
  AlignmentOptions off = o_;
  off.enabled = false;
  EXPECT_EQ(FitAlignment(map_, Batch(10, 10, 40, 0.5, 0, 0, 7), off).outcome, Alignment::Outcome::kOff);
  EXPECT_EQ(FitAlignment(map_, PointBatch{}, o_).outcome, Alignment::Outcome::kTooLittleOverlap);
}

TEST_F(BatchAlignmentTest, NonFinitePointsAreIgnoredAndNeverMakeANaN) {
  PointBatch b = Batch(20, 10, 40, 0.3, 0, 0, 8);
  b.points[0].xyz.z() = NAN;
  b.points[1].var_z = INFINITY;
  b.points[2].var_z = 0;
  const Alignment a = FitAlignment(map_, b, o_);
  ASSERT_EQ(a.outcome, Alignment::Outcome::kAligned);
  EXPECT_TRUE(a.correction.allFinite() && a.covariance.allFinite());
}

// The batches' tilts against the map are the evidence for the references'
// tilt error: with batches each tilted independently by sigma per axis, the
// estimate comes back near sigma; with none, it is the prior.
TEST_F(BatchAlignmentTest, TheTiltSigmaIsEstimatedFromTheTiltsTheBatchesAreFoundAt) {
  AlignmentCounters c;
  AlignmentOptions o;
  EXPECT_NEAR(c.tilt_sigma_deg(o), o.tilt_sigma_prior_deg, 1e-9);
  // Alignments as the fit reports them: gradient g = the batch's tilt minus
  // the map's (an average of n earlier batches', n / (n + 1) = share), whose
  // per-axis variance is sigma^2 (1 + 1/n) = sigma^2 / share.
  const double sigma = std::tan(0.2 * M_PI / 180);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0, sigma / std::sqrt(o.share));
  for (int i = 0; i < 2000; ++i) {
    Alignment a;
    a.outcome = Alignment::Outcome::kAligned;
    a.share = o.share;
    a.gradient = Eigen::Vector2d(n(rng), n(rng));
    c.Count(a);
  }
  EXPECT_NEAR(c.tilt_sigma_deg(o), 0.2, 0.01);
  o.tilt_sigma_prior_deg = -1;
  EXPECT_NE(o.Validate().message().find("align.tilt_sigma_prior_deg"), std::string::npos);
}

TEST_F(BatchAlignmentTest, CountersAndBadOptionsAreNamed) {
  AlignmentCounters c;
  c.Count(FitAlignment(map_, Batch(20, 10, 40, 0.3, 0, 0, 9), o_));
  c.Count(FitAlignment(map_, Batch(10, 10, 40, 5.0, 0, 0, 10), o_));
  c.Count(FitAlignment(map_, Batch(500, 500, 10, 0, 0, 0, 11), o_));
  EXPECT_EQ(c.aligned, 1u);
  EXPECT_EQ(c.refused, 1u);
  EXPECT_EQ(c.too_little_overlap, 1u);
  EXPECT_NEAR(c.max_abs_offset_m, 0.3, 0.02);
  AlignmentOptions bad = o_;
  bad.max_offset_m = -1;
  EXPECT_NE(bad.Validate().message().find("align.max_offset_m"), std::string::npos);
  bad = o_;
  bad.level = 7;
  EXPECT_NE(bad.Validate().message().find("got 7"), std::string::npos);
  EXPECT_TRUE(o_.Validate().ok());
}

}  // namespace
}  // namespace touchdown::map
