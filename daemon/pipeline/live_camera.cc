#include "daemon/pipeline/live_camera.h"

#include <chrono>

namespace touchdown {

double RealtimeNowS() { return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count(); }

GpsInsSample FromState(const link::StateMsg& s) {
  GpsInsSample g;
  g.timestamp = Timestamp::FromSeconds(s.gps_time);
  g.position = link::ToGeodetic(link::GeoPoint{s.lat_rad, s.lon_rad, s.height_m});
  g.roll_rad = s.roll;
  g.pitch_rad = s.pitch;
  g.yaw_rad = s.yaw;
  g.vel_ned_mps = Eigen::Vector3d(s.vel_n, s.vel_e, s.vel_d);
  return g;
}

}  // namespace touchdown
