// Landing-target detection per 640x480 image on one core, with and without
// a board (pasted into rendered terrain), without and with a motion stamp,
// beside OpenCV's findChessboardCornersSB (the peer) on the same images.
#include <random>

#include <Eigen/Geometry>
#include <benchmark/benchmark.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "modules/detection/target_detector.h"
#include "sim/renderer.h"
#include "sim/target_paste.h"
#include "sim/world.h"

namespace touchdown {
namespace {

struct Images {
  PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  std::vector<cv::Mat> with, without;
  std::vector<detection::GroundStamp> with_stamp, without_stamp;
  Images() {
    cv::setNumThreads(1);
    sim::WorldOptions o;
    o.size_east_m = o.size_north_m = 400;
    auto w = sim::World::Build(o);
    sim::ImageOptions io;
    io.noise_sigma = 2;
    const sim::Renderer r(**w, cam, io);
    std::mt19937_64 rng(5);
    sim::TargetViewOptions vo;
    Eigen::Matrix3d nadir;
    nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
    for (int k = 0; k < 8; ++k) {
      const double x = -120 + 30 * k, y = 60 - 15 * k, g = (*w)->HeightAt(x, y);
      const Rigid3d pose(Eigen::AngleAxisd(0.8 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix() * nadir, {x, y, g + 70});
      cv::Mat img = r.Render(pose, 0, static_cast<uint64_t>(k)).image;
      without.push_back(img.clone());
      without_stamp.push_back({cam, pose, g});
      auto v = sim::RandomTargetView(cam, vo, rng);
      sim::PasteTarget(*v, vo, 40, 210, &img);
      cv::GaussianBlur(img, img, cv::Size(0, 0), 0.7);
      with.push_back(img);
      with_stamp.push_back({cam, v->world_from_cam, 0.0});
    }
  }
};
const Images& Data() {
  static const Images d;
  return d;
}

void BM_Detector(benchmark::State& state) {
  const auto& d = Data();
  const bool target = state.range(0), stamped = state.range(1);
  const detection::TargetDetector det{detection::DetectorOptions{}};
  size_t i = 0, found = 0, n = 0;
  for (auto _ : state) {
    const size_t k = i++ % d.with.size();
    const auto& img = target ? d.with[k] : d.without[k];
    const auto* stamp = stamped ? &(target ? d.with_stamp[k] : d.without_stamp[k]) : nullptr;
    auto r = det.Detect(img, stamp);
    found += r.ok() && r->found;
    ++n;
  }
  state.counters["found_rate"] = static_cast<double>(found) / static_cast<double>(n);
}
BENCHMARK(BM_Detector)->ArgNames({"target", "stamped"})->Args({1, 0})->Args({0, 0})->Args({1, 1})->Args({0, 1})->Unit(benchmark::kMillisecond);

void BM_FindChessboardCornersSB(benchmark::State& state) {
  const auto& d = Data();
  const bool target = state.range(0);
  size_t i = 0, found = 0, n = 0;
  std::vector<cv::Point2f> corners;
  for (auto _ : state) {
    const size_t k = i++ % d.with.size();
    found += cv::findChessboardCornersSB(target ? d.with[k] : d.without[k], cv::Size(5, 5), corners, 0);
    ++n;
  }
  state.counters["found_rate"] = static_cast<double>(found) / static_cast<double>(n);
}
BENCHMARK(BM_FindChessboardCornersSB)->ArgNames({"target"})->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace touchdown
