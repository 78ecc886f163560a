#include <opencv2/core.hpp>

#include <gtest/gtest.h>

#include "modules/common/image.h"
#include "modules/common/status.h"

namespace touchdown {
namespace {

StatusOr<int> Half(int x) {
  if (x % 2) return Status::Error("odd: " + std::to_string(x));
  return x / 2;
}
Status Chain(int x) {
  TD_RETURN_IF_ERROR(Half(x).status().WithContext("chain"));
  return Status::Ok();
}

TEST(Status, OkErrorContextAndStatusOr) {
  EXPECT_TRUE(Status::Ok().ok());
  const Status e = Status::Error("bad key 'x'");
  EXPECT_FALSE(e.ok());
  EXPECT_EQ(e.WithContext("camera.yaml").message(), "camera.yaml: bad key 'x'");
  EXPECT_TRUE(Status::Ok().WithContext("ignored").ok());
  auto h = Half(8);
  ASSERT_TRUE(h.ok());
  EXPECT_EQ(*h, 4);
  EXPECT_FALSE(Half(3).ok());
  EXPECT_EQ(Half(3).status().message(), "odd: 3");
  EXPECT_EQ(Chain(5).message(), "chain: odd: 5");
  EXPECT_TRUE(Chain(4).ok());
  const StatusOr<int> from_ok = Status::Ok();  // an OK status is not a value
  EXPECT_FALSE(from_ok.ok());
}

TEST(Image, ValidateMonoAndFloatGrey) {
  EXPECT_TRUE(ValidateMonoImage(cv::Mat(4, 6, CV_8UC1, cv::Scalar(1)), 6, 4).ok());
  EXPECT_TRUE(ValidateMonoImage(cv::Mat(4, 6, CV_16UC1, cv::Scalar(1))).ok());
  EXPECT_NE(ValidateMonoImage(cv::Mat()).message().find("empty"), std::string::npos);
  EXPECT_NE(ValidateMonoImage(cv::Mat(4, 6, CV_8UC3)).message().find("single-channel"), std::string::npos);
  EXPECT_NE(ValidateMonoImage(cv::Mat(4, 6, CV_32FC1)).message().find("8- or 16-bit"), std::string::npos);
  EXPECT_NE(ValidateMonoImage(cv::Mat(4, 6, CV_8UC1), 8, 4).message().find("expected 8x4"), std::string::npos);
  const cv::Mat g16 = ToFloatGrey(cv::Mat(2, 2, CV_16UC1, cv::Scalar(257 * 100)));
  EXPECT_EQ(g16.type(), CV_32FC1);
  EXPECT_FLOAT_EQ(g16.at<float>(1, 1), 100.0f);
  EXPECT_FLOAT_EQ(ToFloatGrey(cv::Mat(2, 2, CV_8UC1, cv::Scalar(37))).at<float>(0, 0), 37.0f);
}

}  // namespace
}  // namespace touchdown
