#pragma once
// One GPS/INS (vehicle state) sample: body (forward-right-down) position and
// attitude w.r.t. local NED, as the flight computer or INS reports it.

#include <Eigen/Core>

#include "modules/common/geodesy.h"
#include "modules/common/time.h"

namespace touchdown {

struct GpsInsSample {
  Timestamp timestamp;
  Geodetic position;
  double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
  Eigen::Vector3d vel_ned_mps = Eigen::Vector3d::Zero();
};

}  // namespace touchdown
