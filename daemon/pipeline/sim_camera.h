#pragma once
// The simulated vehicle's camera as the pipeline's frame source (touchdownd
// sim mode): frames rendered from the flight-computer simulator's true
// pose on the mission clock, GPS/INS (and the world's IMU, when it has one)
// synthesised between them from the flight model's motion history.

#include <atomic>
#include <functional>
#include <optional>
#include <random>

#include <Eigen/Core>

#include "daemon/pipeline/pipeline.h"
#include "modules/common/clock.h"
#include "modules/common/geodesy.h"
#include "sim/flight_sim.h"
#include "sim/render_sequence.h"
#include "sim/gpsins.h"
#include "sim/imu.h"
#include "sim/renderer.h"
#include "sim/world.h"

namespace touchdown {

// World ENU <-> the flight simulator's ENU (its origin is the start point).
struct SimWorldFrames {
  const LocalFrame& world;
  const LocalFrame& sim;
  Eigen::Vector3d SimToWorld(const Eigen::Vector3d& p) const { return world.ToEnu(sim.ToGeodetic(p)); }
  Eigen::Vector3d WorldToSim(const Eigen::Vector3d& p) const { return sim.ToEnu(world.ToGeodetic(p)); }
};

// The camera of the simulated vehicle: each frame rendered from the vehicle's
// true pose at the frame time on the mission clock; GPS/INS samples between
// frames from the true motion at their times, with the world's GPS/INS
// errors; with the world's `imu:` enabled, IMU samples at its rate from the
// same motion (body rate from the attitudes, specific force from the
// velocities half a sample either side), with its grade's errors.
class SimCamera final : public FrameSource {
 public:
  SimCamera(const sim::RenderJob& job, const sim::World& world, const sim::FlightComputerSim& fc, Clock* clock, SimWorldFrames frames,
            const std::atomic<bool>& done)
      : job_(job), renderer_(world, job.camera, job.image), fc_(fc), clock_(clock), frames_(frames), done_(done),
        body_from_cam_(sim::JobCamFromBody(job).Inverse()), rng_(job.world.seed + 17),
        errors_(job.gpsins, job.world.seed + 29), imu_errors_(job.imu, job.world.seed + 31) {}

  double frame_interval_s() const override { return 1 / job_.frame_rate_hz; }
  StatusOr<std::optional<SourceItem>> Next() override;
  bool live() const override { return true; }
  void SetStart(Timestamp t) { start_ = t; }
  // Pace the simulation to its consumer: from each frame's time, hold
  // `clock` while `behind()` (the pipeline has not taken the last frame) and
  // while the frame renders, so no frame is dropped and rendering costs no
  // simulated time: the whole simulation slows instead (tests, sanitizer
  // builds, a slow machine). Off: frames come in real time and a slow
  // pipeline drops them, as on the vehicle.
  void PaceTo(std::function<bool()> behind, WallClock* clock) {
    behind_ = std::move(behind);
    pace_clock_ = clock;
  }
  int frames() const { return static_cast<int>(k_.load()); }

  // Fault injection (the sim mission's sim.faults, `make chaos`), from any
  // thread; times are the clock's seconds. A stall delivers no frame until
  // then (the frames due meanwhile are lost, their sequence numbers
  // skipped); corrupt frames replace the next `n` images, in turn, with an
  // all-black one, uniform noise and one of half the size; a GPS/INS gap
  // withholds the samples due until then.
  void StallUntil(double t_s) { stall_until_ = t_s; }
  void CorruptNext(int n) { corrupt_ += n; }
  void WithholdGpsInsUntil(double t_s) { gpsins_gap_until_ = t_s; }
  int frames_lost_to_stalls() const { return static_cast<int>(stalled_.load()); }
  // IMU samples delivered (0 without the world's imu:).
  uint64_t imu_samples() const { return imu_samples_.load(); }

 private:
  // The true body pose and velocity at t, interpolated in the flight model's
  // history (held at its ends).
  struct Motion {
    Rigid3d world_from_body;
    Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  };
  Motion MotionAt(const std::vector<sim::FlightComputerSim::Motion>& history, double t) const;
  ImuSample TrueImuAt(const std::vector<sim::FlightComputerSim::Motion>& history, double t) const;
  // The simulator's GPS/INS model (sim::NoisyGpsIns) on the interpolated true state.
  GpsInsSample Sample(double t, const Rigid3d& world_from_body, const Eigen::Vector3d& velocity);

  const sim::RenderJob& job_;
  const sim::Renderer renderer_;
  const sim::FlightComputerSim& fc_;
  Clock* clock_;
  SimWorldFrames frames_;
  const std::atomic<bool>& done_;
  Rigid3d body_from_cam_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n01_{0, 1};
  sim::GpsInsErrors errors_;  // the unit's correlated errors (off by default)
  sim::ImuErrors imu_errors_;
  std::atomic<uint64_t> imu_samples_{0};
  double next_imu_ = -1e300;
  Timestamp start_;
  std::function<bool()> behind_;
  WallClock* pace_clock_ = nullptr;
  std::atomic<uint64_t> k_{0}, stalled_{0};  // delivered; lost to stalls (sequence = k_ + stalled_)
  std::atomic<double> stall_until_{-1}, gpsins_gap_until_{-1};
  std::atomic<int> corrupt_{0};
  int corrupted_ = 0;
  bool started_ = false;
  double last_t_ = 0, next_gps_ = -1e300;
};

}  // namespace touchdown
