#pragma once
// GPS/INS samples as motion-stamping input: validated, ordered, and
// interpolated to frame times (DESIGN §6). The "gpsins" method — raw GPS/INS
// through cam_from_body — is the baseline every stamping method must beat.

#include <optional>
#include <string>
#include <vector>

#include "modules/common/geodesy.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"

namespace touchdown::stamping {

// World (ENU) pose of the body (FRD) from one sample.
Rigid3d WorldFromBody(const GpsInsSample& s, const LocalFrame& frame);

// How much GPS/INS history the online stampers keep behind the newest frame.
constexpr double kGpsHistoryHorizonS = 60;

class GpsInsHistory {
 public:
  struct Entry {
    double t = 0;
    Rigid3d world_from_body;
    Eigen::Vector3d vel_enu = Eigen::Vector3d::Zero();  // body velocity, ENU
    bool has_vel = false;                               // false when the sample's velocity was not finite
  };
  struct Counters {
    uint64_t accepted = 0, rejected_nonfinite = 0, rejected_out_of_order = 0, rejected_duplicate = 0;
  };

  explicit GpsInsHistory(const LocalFrame& frame) : frame_(frame) {}
  // Policy: a sample with a non-finite field, or stamped at or before the
  // last one (duplicate / out of order), is rejected and counted; the error names why.
  Status Add(const GpsInsSample& s);

  // Linear position / slerp attitude between the samples around t; nullopt
  // outside the samples or across a gap longer than `max_gap_s`.
  std::optional<Rigid3d> WorldFromBodyAt(double t, double max_gap_s = 0.5) const;
  // Forgets samples before t (keeping the last one before it, so t itself
  // still interpolates); amortised, O(1) per sample. The online stampers
  // call it with kGpsHistoryHorizonS so a long flight's history stays bounded.
  void DropBefore(double t);
  // Samples with t in [t0, t1].
  std::vector<Entry> Between(double t0, double t1) const;
  // Body displacement over [t0, t1] from the velocities (trapezoid rule
  // over the samples, interpolated at the ends) and the number of samples
  // it used; nullopt outside the samples, across a gap over `max_gap_s` or
  // where a sample has no velocity.
  struct Displacement {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    int samples = 0;
  };
  std::optional<Displacement> DisplacementBetween(double t0, double t1, double max_gap_s = 0.5) const;
  const std::vector<Entry>& entries() const { return entries_; }
  const Counters& counters() const { return counters_; }

 private:
  LocalFrame frame_;
  std::vector<Entry> entries_;
  Counters counters_;
};

}  // namespace touchdown::stamping
