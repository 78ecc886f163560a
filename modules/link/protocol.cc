#include "modules/link/protocol.h"

#include <cmath>
#include <cstring>

namespace touchdown::link {
namespace {

class Out {
 public:
  template <typename T>
  void Put(T v) {  // x86-64 and ARM (the targets) are little-endian; guarded below
    const size_t at = bytes.size();
    bytes.resize(at + sizeof(T));
    std::memcpy(bytes.data() + at, &v, sizeof(T));
  }
  std::vector<uint8_t> bytes;
};
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the link codec assumes a little-endian host");

class In {
 public:
  explicit In(const uint8_t* p) : p_(p) {}
  template <typename T>
  T Get() {
    T v;
    std::memcpy(&v, p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }

 private:
  const uint8_t* p_;
};

bool Finite(double v) { return std::isfinite(v); }
bool GeoOk(const GeoPoint& g) {
  return Finite(g.lat_rad) && Finite(g.lon_rad) && Finite(g.height_m) && std::abs(g.lat_rad) <= M_PI / 2 &&
         std::abs(g.lon_rad) <= M_PI && g.height_m >= -1000 && g.height_m <= 100000;
}
bool InRange(float v, float lo, float hi) { return std::isfinite(v) && v >= lo && v <= hi; }

void PutGeo(Out& o, const GeoPoint& g) {
  o.Put(g.lat_rad);
  o.Put(g.lon_rad);
  o.Put(g.height_m);
}
GeoPoint GetGeo(In& in) {
  GeoPoint g;
  g.lat_rad = in.Get<double>();
  g.lon_rad = in.Get<double>();
  g.height_m = in.Get<double>();
  return g;
}

size_t ExpectedLength(uint8_t id) {
  switch (static_cast<MsgId>(id)) {
    case MsgId::kWaypoint: return kWaypointPayload;
    case MsgId::kState: return kStatePayload;
    case MsgId::kHeartbeat: return kHeartbeatPayload;
    case MsgId::kOperator: return kOperatorPayload;
  }
  return 0;
}

}  // namespace

uint16_t Crc16CcittFalse(const uint8_t* data, size_t n) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    crc ^= static_cast<uint16_t>(data[i]) << 8;
    for (int b = 0; b < 8; ++b) crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021) : static_cast<uint16_t>(crc << 1);
  }
  return crc;
}

bool Valid(const WaypointMsg& m) {
  return Finite(m.gps_time) && GeoOk(m.past) && GeoOk(m.current) && GeoOk(m.next) && InRange(m.v_cruise1, 0, 100) &&
         InRange(m.v_cruise2, 0, 100) && InRange(m.v_vert, 0, 20) && InRange(m.yaw_rate, 0, 10) &&
         static_cast<uint16_t>(m.mode) <= 4;
}
bool Valid(const StateMsg& m) {
  return Finite(m.gps_time) && GeoOk({m.lat_rad, m.lon_rad, m.height_m}) && InRange(m.vel_n, -200, 200) &&
         InRange(m.vel_e, -200, 200) && InRange(m.vel_d, -200, 200) && InRange(m.roll, -M_PI, M_PI) &&
         InRange(m.pitch, -M_PI / 2, M_PI / 2) && InRange(m.yaw, -2 * M_PI, 2 * M_PI) && InRange(m.p, -50, 50) &&
         InRange(m.q, -50, 50) && InRange(m.r, -50, 50);
}
bool Valid(const HeartbeatMsg& m) { return Finite(m.time) && m.source <= 1; }
bool Valid(const OperatorMsg& m) {
  const uint8_t c = static_cast<uint8_t>(m.command);
  return c >= 1 && c <= 4;
}

std::vector<uint8_t> Encode(const Message& msg) {
  Out p;
  uint8_t id = 0;
  if (const auto* w = std::get_if<WaypointMsg>(&msg)) {
    id = static_cast<uint8_t>(MsgId::kWaypoint);
    p.Put(w->gps_time);
    PutGeo(p, w->past);
    PutGeo(p, w->current);
    PutGeo(p, w->next);
    p.Put(w->v_cruise1);
    p.Put(w->v_cruise2);
    p.Put(w->v_vert);
    p.Put(w->yaw_rate);
    p.Put(static_cast<uint16_t>(w->mode));
    uint32_t sum = 0;
    for (uint8_t b : p.bytes) sum += b;
    p.Put(static_cast<uint16_t>(sum & 0xFFFF));
  } else if (const auto* s = std::get_if<StateMsg>(&msg)) {
    id = static_cast<uint8_t>(MsgId::kState);
    p.Put(s->gps_time);
    p.Put(s->lat_rad);
    p.Put(s->lon_rad);
    p.Put(s->height_m);
    for (float f : {s->vel_n, s->vel_e, s->vel_d, s->roll, s->pitch, s->yaw, s->p, s->q, s->r}) p.Put(f);
    p.Put(s->status);
  } else if (const auto* h = std::get_if<HeartbeatMsg>(&msg)) {
    id = static_cast<uint8_t>(MsgId::kHeartbeat);
    p.Put(h->time);
    p.Put(h->source);
    p.Put(h->health);
  } else if (const auto* op = std::get_if<OperatorMsg>(&msg)) {
    id = static_cast<uint8_t>(MsgId::kOperator);
    p.Put(static_cast<uint8_t>(op->command));
    p.Put(op->sequence);
  }
  const size_t n = p.bytes.size();
  std::vector<uint8_t> f(5 + n);
  f[0] = 0x55;
  f[1] = 0xAA;
  f[2] = id;
  f[3] = static_cast<uint8_t>(n & 0xFF);
  f[4] = static_cast<uint8_t>(n >> 8);
  if (n > 0) std::memcpy(f.data() + 5, p.bytes.data(), n);
  const uint16_t crc = Crc16CcittFalse(f.data() + 2, f.size() - 2);
  f.push_back(static_cast<uint8_t>(crc & 0xFF));
  f.push_back(static_cast<uint8_t>(crc >> 8));
  return f;
}

void Decoder::Feed(const uint8_t* data, size_t n) {
  if (pos_ > 4096 && pos_ * 2 > buf_.size()) {  // compact
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(pos_));
    pos_ = 0;
  }
  buf_.insert(buf_.end(), data, data + n);
  counters_.bytes += n;
}

std::optional<Message> Decoder::Next() {
  for (;;) {
    // Resynchronise on 0x55 0xAA.
    while (pos_ < buf_.size() && !(buf_[pos_] == 0x55 && (pos_ + 1 >= buf_.size() || buf_[pos_ + 1] == 0xAA))) {
      ++pos_;
      ++counters_.garbage_bytes;
    }
    if (buf_.size() - pos_ < 5) return std::nullopt;  // need the header
    const uint8_t* f = buf_.data() + pos_;
    const uint8_t id = f[2];
    const size_t len = static_cast<size_t>(f[3]) | (static_cast<size_t>(f[4]) << 8);
    const size_t expected = ExpectedLength(id);
    if (expected == 0 || len != expected) {
      ++(expected == 0 ? counters_.unknown_id : counters_.bad_length);
      pos_ += 1;  // not a frame start after all: resynchronise past it
      continue;
    }
    if (buf_.size() - pos_ < 5 + len + 2) return std::nullopt;  // wait for the rest
    const uint16_t crc = static_cast<uint16_t>(f[5 + len] | (f[6 + len] << 8));
    if (Crc16CcittFalse(f + 2, 3 + len) != crc) {
      ++counters_.bad_crc;
      pos_ += 1;
      continue;
    }
    In in(f + 5);
    std::optional<Message> out;
    bool checksum_ok = true;
    switch (static_cast<MsgId>(id)) {
      case MsgId::kWaypoint: {
        WaypointMsg w;
        w.gps_time = in.Get<double>();
        w.past = GetGeo(in);
        w.current = GetGeo(in);
        w.next = GetGeo(in);
        w.v_cruise1 = in.Get<float>();
        w.v_cruise2 = in.Get<float>();
        w.v_vert = in.Get<float>();
        w.yaw_rate = in.Get<float>();
        w.mode = static_cast<FlightMode>(in.Get<uint16_t>());
        const uint16_t sum_field = in.Get<uint16_t>();
        uint32_t sum = 0;
        for (size_t i = 0; i < 98; ++i) sum += f[5 + i];
        checksum_ok = (sum & 0xFFFF) == sum_field;
        if (checksum_ok && Valid(w)) out = w;
        break;
      }
      case MsgId::kState: {
        StateMsg s;
        s.gps_time = in.Get<double>();
        s.lat_rad = in.Get<double>();
        s.lon_rad = in.Get<double>();
        s.height_m = in.Get<double>();
        float* fields[] = {&s.vel_n, &s.vel_e, &s.vel_d, &s.roll, &s.pitch, &s.yaw, &s.p, &s.q, &s.r};
        for (float* v : fields) *v = in.Get<float>();
        s.status = in.Get<uint16_t>();
        if (Valid(s)) out = s;
        break;
      }
      case MsgId::kHeartbeat: {
        HeartbeatMsg h;
        h.time = in.Get<double>();
        h.source = in.Get<uint8_t>();
        h.health = in.Get<uint8_t>();
        if (Valid(h)) out = h;
        break;
      }
      case MsgId::kOperator: {
        OperatorMsg o;
        o.command = static_cast<OperatorCommand>(in.Get<uint8_t>());
        o.sequence = in.Get<uint32_t>();
        if (Valid(o)) out = o;
        break;
      }
    }
    pos_ += 5 + len + 2;  // a well-formed frame is consumed even when its content is rejected
    if (!checksum_ok) {
      ++counters_.bad_checksum;
      continue;
    }
    if (!out) {
      ++counters_.bad_value;
      continue;
    }
    ++counters_.frames_ok;
    return out;
  }
}

}  // namespace touchdown::link
