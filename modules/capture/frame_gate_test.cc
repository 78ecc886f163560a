// The frame-quality gate: black, blown-out and uniform frames are caught,
// by cause, in 8 and 16 bits; dim or low-contrast terrain that the tracker
// can still use passes.
#include "modules/capture/frame_gate.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace touchdown::capture {
namespace {

// Terrain-like texture: smoothed noise around `mean` with spread `spread`.
cv::Mat Terrain(double mean, double spread, int depth = CV_8U, uint64_t seed = 1) {
  cv::Mat f(240, 320, CV_32F);
  cv::RNG rng(seed);
  rng.fill(f, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(f, f, {0, 0}, 2);
  cv::Scalar m, s;
  cv::meanStdDev(f, m, s);
  f = (f - m[0]) / s[0] * spread + mean;
  cv::Mat out;
  f.convertTo(out, depth, depth == CV_16U ? 257.0 : 1.0);
  return out;
}

cv::Mat Uniform(double level, double noise, int depth = CV_8U) {
  cv::Mat f(240, 320, CV_32F);
  cv::RNG rng(7);
  rng.fill(f, cv::RNG::NORMAL, level, noise);
  cv::Mat out;
  f.convertTo(out, depth, depth == CV_16U ? 257.0 : 1.0);
  return out;
}

TEST(FrameGate, CatchesBlackBlownOutAndUniformFramesByCause) {
  const FrameGateOptions o;
  ASSERT_TRUE(o.Validate().ok());
  for (int depth : {CV_8U, CV_16U}) {
    SCOPED_TRACE(depth == CV_8U ? "8 bit" : "16 bit");
    EXPECT_EQ(CheckFrame(Terrain(120, 30, depth), o), FrameFault::kNone);
    EXPECT_EQ(CheckFrame(Terrain(25, 8, depth), o), FrameFault::kNone);    // dusk: dim, little contrast, usable
    EXPECT_EQ(CheckFrame(Terrain(230, 10, depth), o), FrameFault::kNone);  // bright, partly clipped
    EXPECT_EQ(CheckFrame(Uniform(1, 1, depth), o), FrameFault::kDark);     // lens cap / black frame with read noise
    EXPECT_EQ(CheckFrame(cv::Mat::zeros(240, 320, depth), o), FrameFault::kDark);
    EXPECT_EQ(CheckFrame(Uniform(255, 0.5, depth), o), FrameFault::kSaturated);
    EXPECT_EQ(CheckFrame(Uniform(128, 0.5, depth), o), FrameFault::kNoContrast);  // blanked sensor
  }
  const FrameLevels l = MeasureFrameLevels(Terrain(120, 30), o);
  EXPECT_NEAR(l.p5_grey, 120 - 1.645 * 30, 4);
  EXPECT_NEAR(l.p95_grey, 120 + 1.645 * 30, 4);
  EXPECT_LT(l.dark_fraction, 0.01);
  EXPECT_STREQ(FrameFaultName(FrameFault::kNoContrast), "no contrast");
}

TEST(FrameGate, DisabledPassesEverythingAndBadOptionsAreNamed) {
  FrameGateOptions o;
  o.enabled = false;
  EXPECT_EQ(CheckFrame(cv::Mat::zeros(240, 320, CV_8U), o), FrameFault::kNone);
  FrameGateOptions bad;
  bad.max_dark_fraction = 1.5;
  EXPECT_NE(bad.Validate().message().find("max_dark_fraction"), std::string::npos);
  bad = FrameGateOptions();
  bad.saturated_level = 0.01;
  EXPECT_NE(bad.Validate().message().find("saturated_level"), std::string::npos);
  bad = FrameGateOptions();
  bad.min_contrast_grey = NAN;
  EXPECT_NE(bad.Validate().message().find("min_contrast_grey"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::capture
