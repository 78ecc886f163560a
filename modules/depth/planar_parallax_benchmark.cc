// RMFPP per-frame update of one reference at 640x480 on one core, beside
// OpenCV StereoSGBM on the same pair (the peer), in the same binary.

#include <benchmark/benchmark.h>

#include <memory>

#include "modules/depth/planar_parallax.h"
#include "modules/depth/sgbm_baseline.h"
#include "sim/renderer.h"
#include "sim/trajectory.h"

namespace touchdown::depth {
namespace {

struct Scene {
  std::unique_ptr<sim::World> world;
  std::vector<cv::Mat> images;
  std::vector<Rigid3d> poses;
  PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
};

const Scene& GetScene() {
  static Scene s = [] {
    Scene sc;
    sim::WorldOptions wo;
    auto w = sim::World::Build(wo);
    sc.world = std::move(*w);
    const sim::Renderer r(*sc.world, sc.cam, sim::ImageOptions{});
    for (int k = 0; k < 40; ++k) {
      const Eigen::Vector3d c(0, -100 + 1.6 * k, sc.world->HeightAt(0, -100) + 120);
      const Rigid3d pose = Rigid3d(EnuFromNed(), c) * sim::CamFromBodyTilted(0).Inverse();
      sc.images.push_back(r.Render(pose, 0, k).image);
      sc.poses.push_back(pose);
    }
    return sc;
  }();
  return s;
}

void BM_RmfppFrameUpdate640x480(benchmark::State& state) {
  const Scene& s = GetScene();
  PlanarParallax::Options o;
  o.threads = 1;
  PlanarParallax pp(s.cam.K(), 640, 480, o);
  const ReferencePlane plane = PlaneFromHeight(s.world->HeightAt(0, -100), s.poses[0]);
  int k = 1;
  (void)pp.Reset(s.images[0], s.poses[0], plane);
  for (auto _ : state) {
    if (k == 40) {
      state.PauseTiming();
      (void)pp.Reset(s.images[0], s.poses[0], plane);
      k = 1;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(pp.AddFrame(s.images[k], s.poses[k]));
    ++k;
  }
  state.counters["Mpixels_per_s"] = benchmark::Counter(640.0 * 480 * 1e-6 * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RmfppFrameUpdate640x480)->Unit(benchmark::kMillisecond)->MinTime(2.0);

// Emitting a converged reference's points (once per reference, every
// reference_stride frames): arg 1 with the fine read-out for the map's
// finest level, 0 without.
void BM_RmfppPoints640x480(benchmark::State& state) {
  const Scene& s = GetScene();
  PlanarParallax::Options o;
  o.threads = 1;
  o.fine_window_radius = state.range(0) ? 1 : -1;
  PlanarParallax pp(s.cam.K(), 640, 480, o);
  (void)pp.Reset(s.images[0], s.poses[0], PlaneFromHeight(s.world->HeightAt(0, -100), s.poses[0]));
  for (int k = 1; k < 40; ++k) (void)pp.AddFrame(s.images[k], s.poses[k]);
  PlanarParallax::FilterOptions f;
  f.max_rel_sigma = 1e-3;
  size_t n = 0;
  for (auto _ : state) {
    const PointBatch b = pp.Points(f);
    n = b.points.size();
    benchmark::DoNotOptimize(b.points.data());
  }
  state.counters["points"] = static_cast<double>(n);
}
BENCHMARK(BM_RmfppPoints640x480)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(1.0);

void BM_SgbmPair640x480(benchmark::State& state) {
  const Scene& s = GetScene();
  for (auto _ : state) {
    benchmark::DoNotOptimize(SgbmDepthFromPair(s.images[0], s.poses[0], s.images[39], s.poses[39], s.cam.K(), 120, {}));
  }
}
BENCHMARK(BM_SgbmPair640x480)->Unit(benchmark::kMillisecond)->MinTime(2.0);

}  // namespace
}  // namespace touchdown::depth
