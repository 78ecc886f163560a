#include "modules/link/protocol.h"

namespace touchdown::link {

WaypointMsg ToWaypointMsg(const EnuWaypoint& w, const LocalFrame& frame, double gps_time) {
  auto geo = [&](const Eigen::Vector3d& enu) { return ToGeoPoint(frame.ToGeodetic(enu)); };
  WaypointMsg m;
  m.gps_time = gps_time;
  m.past = geo(w.past);
  m.current = geo(w.current);
  m.next = geo(w.next);
  m.v_cruise1 = w.v_cruise1;
  m.v_cruise2 = w.v_cruise2;
  m.v_vert = w.v_vert;
  m.yaw_rate = w.yaw_rate;
  m.mode = w.mode;
  return m;
}

EnuWaypoint FromWaypointMsg(const WaypointMsg& m, const LocalFrame& frame) {
  auto enu = [&](const GeoPoint& g) { return frame.ToEnu(ToGeodetic(g)); };
  EnuWaypoint w;
  w.past = enu(m.past);
  w.current = enu(m.current);
  w.next = enu(m.next);
  w.v_cruise1 = m.v_cruise1;
  w.v_cruise2 = m.v_cruise2;
  w.v_vert = m.v_vert;
  w.yaw_rate = m.yaw_rate;
  w.mode = m.mode;
  return w;
}

}  // namespace touchdown::link
