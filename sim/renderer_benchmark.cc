// Render speed on one core for a 4 km^2 world (2 km x 2 km at 0.25 m:
// 64 M posts), nadir at 120 m AGL and tilted 30 deg, 640x480 and 1280x960.
// Goal (issue 2): >= 20 frames/s at 640x480.

#include <benchmark/benchmark.h>

#include <memory>

#include "sim/renderer.h"
#include "sim/trajectory.h"

namespace touchdown::sim {
namespace {

const World& BigWorld() {
  static std::unique_ptr<World> world = [] {
    WorldOptions o;
    o.size_east_m = o.size_north_m = 2000;  // 4 km^2
    o.obstacles = {40, 600, 1500, 3, 15};
    o.procedural.plateaus = 30;
    o.procedural.ramps = 18;
    auto w = World::Build(o);
    return std::move(*w);
  }();
  return *world;
}

void BM_Render(benchmark::State& state) {
  const World& world = BigWorld();
  const int width = static_cast<int>(state.range(0)), height = width * 3 / 4;
  const double tilt = static_cast<double>(state.range(1));
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(width, height, 60);
  ImageOptions io;
  io.threads = 1;
  const Renderer renderer(world, cam, io);
  double t = 0;
  for (auto _ : state) {
    // Fly north along x = 0 so every frame sees new ground.
    const Eigen::Vector3d p(0, -300 + 8 * t, world.HeightAt(0, -300 + 8 * t) + 120);
    const Rigid3d pose = Rigid3d(EnuFromNed(), p) * CamFromBodyTilted(tilt).Inverse();
    benchmark::DoNotOptimize(renderer.Render(pose, t, 1));
    t += 0.2;
  }
  state.SetItemsProcessed(state.iterations());  // frames
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["Mpixels_per_s"] =
      benchmark::Counter(1e-6 * width * height * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Render)->Args({640, 0})->Args({640, 30})->Args({1280, 0})->Unit(benchmark::kMillisecond)->MinTime(2.0);

void BM_BuildWorld1km2(benchmark::State& state) {
  for (auto _ : state) {
    WorldOptions o;
    o.threads = 1;
    benchmark::DoNotOptimize(World::Build(o));
  }
}
BENCHMARK(BM_BuildWorld1km2)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace touchdown::sim
