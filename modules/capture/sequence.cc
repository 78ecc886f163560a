#include "modules/capture/sequence.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <optional>
#include <cstring>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>

#include "modules/common/files.h"

namespace touchdown {
namespace fs = std::filesystem;
namespace {

// The image size from its file header, before anything is decoded (a
// 30000 x 30000 frame must not allocate 960 MB to be refused): PNG, PNM,
// TIFF (baseline, either byte order) and JPEG. nullopt: not one of those or
// no size found.
std::optional<std::pair<int64_t, int64_t>> HeaderSize(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> h(64 * 1024);
  in.read(reinterpret_cast<char*>(h.data()), static_cast<std::streamsize>(h.size()));
  h.resize(static_cast<size_t>(in.gcount()));
  auto be = [&](size_t at, int n) {
    int64_t v = 0;
    for (int k = 0; k < n; ++k) v = (v << 8) | h[at + k];
    return v;
  };
  if (h.size() >= 24 && std::memcmp(h.data(), "\x89PNG\r\n\x1a\n", 8) == 0) return std::pair{be(16, 4), be(20, 4)};
  if (h.size() >= 3 && h[0] == 'P' && h[1] >= '1' && h[1] <= '6') {  // PNM: P5 W H MAXVAL (comments allowed)
    std::string text(h.begin() + 2, h.end());
    std::istringstream ss(text);
    std::string tok;
    std::vector<int64_t> v;
    while (v.size() < 2 && ss >> tok) {
      if (tok[0] == '#') {
        std::getline(ss, tok);
        continue;
      }
      try {
        v.push_back(std::stoll(tok));
      } catch (...) {
        return std::nullopt;
      }
    }
    if (v.size() == 2) return std::pair{v[0], v[1]};
    return std::nullopt;
  }
  if (h.size() >= 8 && ((h[0] == 'I' && h[1] == 'I') || (h[0] == 'M' && h[1] == 'M'))) {  // TIFF: the first IFD's 256/257
    const bool le = h[0] == 'I';
    auto rd = [&](size_t at, int n) -> int64_t {
      if (at + n > h.size()) return -1;
      int64_t v = 0;
      for (int k = 0; k < n; ++k) v |= static_cast<int64_t>(h[at + (le ? k : n - 1 - k)]) << (8 * k);
      return v;
    };
    const int64_t ifd = rd(4, 4), n = rd(static_cast<size_t>(std::max<int64_t>(ifd, 0)), 2);
    if (ifd < 8 || n < 0) return std::nullopt;
    int64_t w = -1, hh = -1;
    for (int64_t e = 0; e < n; ++e) {
      const size_t at = static_cast<size_t>(ifd + 2 + 12 * e);
      const int64_t tag = rd(at, 2), type = rd(at + 2, 2);
      const int64_t val = type == 3 ? rd(at + 8, 2) : rd(at + 8, 4);
      if (tag == 256) w = val;
      if (tag == 257) hh = val;
    }
    if (w >= 0 && hh >= 0) return std::pair{w, hh};
    return std::nullopt;
  }
  if (h.size() >= 4 && h[0] == 0xFF && h[1] == 0xD8) {  // JPEG: the first SOFn segment
    for (size_t at = 2; at + 9 < h.size();) {
      if (h[at] != 0xFF) return std::nullopt;
      const int m = h[at + 1];
      if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) return std::pair{be(at + 7, 2), be(at + 5, 2)};
      at += 2 + static_cast<size_t>(be(at + 2, 2));
    }
  }
  return std::nullopt;
}

// A frames.csv path must name a file inside the sequence directory:
// relative, and still inside once symbolic links are resolved.
Status ConfinedToDirectory(const std::string& dir, const std::string& file) {
  const fs::path rel(file);
  if (file.empty() || rel.is_absolute()) return Status::Error("frame file '" + file + "' must be a path relative to the sequence");
  for (const auto& part : rel) {
    if (part == "..") return Status::Error("frame file '" + file + "' leaves the sequence directory");
  }
  std::error_code ec;
  const fs::path root = fs::canonical(dir, ec);
  const fs::path real = fs::weakly_canonical(fs::path(dir) / rel, ec);
  const std::string r = root.string() + "/", p = real.string();
  if (ec || p.compare(0, r.size(), r) != 0) return Status::Error("frame file '" + file + "' resolves outside the sequence directory");
  return Status::Ok();
}

std::string Fmt(const char* fmt, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v);
  return buf;
}

StatusOr<std::vector<double>> Numbers(const YAML::Node& node, size_t count, const std::string& what) {
  if (!node || !node.IsSequence() || node.size() != count) {
    return Status::Error(what + " must be a list of " + std::to_string(count) + " numbers");
  }
  std::vector<double> v;
  for (const auto& n : node) {
    try {
      v.push_back(n.as<double>());
    } catch (const YAML::Exception&) {
      return Status::Error(what + " has a non-numeric entry");
    }
    if (!std::isfinite(v.back())) return Status::Error(what + " has a non-finite entry");
  }
  return v;
}

// Splits a CSV line; returns false if a field is not a finite number.
bool ParseDoubles(const std::string& line, std::vector<double>* out) {
  out->clear();
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) {
    char* end = nullptr;
    const double v = std::strtod(field.c_str(), &end);
    if (end == field.c_str() || !std::isfinite(v)) return false;
    while (*end == ' ' || *end == '\r') ++end;
    if (*end != '\0') return false;
    out->push_back(v);
  }
  return true;
}

const char kGpsInsHeader[] = "timestamp_s,lat_deg,lon_deg,height_m,roll_rad,pitch_rad,yaw_rad,vn_mps,ve_mps,vd_mps";
const char kFramesHeader[] = "index,timestamp_s,file";

std::string Trim(std::string s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ')) s.pop_back();
  return s;
}

}  // namespace

Status WriteCameraYaml(const std::string& path, const SequenceCamera& c) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "width" << YAML::Value << c.camera.width();
  e << YAML::Key << "height" << YAML::Value << c.camera.height();
  e << YAML::Key << "K" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) e << c.camera.K()(r, k);
  e << YAML::EndSeq;
  const Distortion& d = c.camera.distortion();
  e << YAML::Key << "distortion" << YAML::Value << YAML::Flow << YAML::BeginSeq << d.k1 << d.k2 << d.p1 << d.p2
    << d.k3 << YAML::EndSeq;
  e << YAML::Key << "cam_from_body" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "R" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) e << c.cam_from_body.R(r, k);
  e << YAML::EndSeq;
  e << YAML::Key << "t" << YAML::Value << YAML::Flow << YAML::BeginSeq << c.cam_from_body.t.x()
    << c.cam_from_body.t.y() << c.cam_from_body.t.z() << YAML::EndSeq;
  e << YAML::EndMap << YAML::EndMap;
  std::ofstream out(path);
  out << e.c_str() << "\n";
  out.close();
  return out ? Status::Ok() : Status::Error(path + ": cannot write");
}

StatusOr<SequenceCamera> ReadCameraYaml(const std::string& path) {
  auto text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  YAML::Node root;
  try {
    root = YAML::Load(*text);
  } catch (const YAML::Exception& ex) {
    return Status::Error(path + ": " + ex.what());
  }
  if (!root.IsMap()) return Status::Error(path + ": not a YAML map");
  int w = 0, h = 0;
  try {
    w = root["width"].as<int>();
    h = root["height"].as<int>();
  } catch (const YAML::Exception&) {
    return Status::Error(path + ": width and height must be integers");
  }
  auto K = Numbers(root["K"], 9, path + ": K");
  if (!K.ok()) return K.status();
  auto d = Numbers(root["distortion"], 5, path + ": distortion");
  if (!d.ok()) return d.status();
  const YAML::Node cfb = root["cam_from_body"];
  if (!cfb || !cfb.IsMap()) return Status::Error(path + ": cam_from_body must be a map with R and t");
  auto R = Numbers(cfb["R"], 9, path + ": cam_from_body.R");
  if (!R.ok()) return R.status();
  auto t = Numbers(cfb["t"], 3, path + ": cam_from_body.t");
  if (!t.ok()) return t.status();
  SequenceCamera c;
  Eigen::Matrix3d Km, Rm;
  for (int k = 0; k < 9; ++k) {
    Km(k / 3, k % 3) = (*K)[k];
    Rm(k / 3, k % 3) = (*R)[k];
  }
  c.camera = PinholeCamera(w, h, Km, Distortion{(*d)[0], (*d)[1], (*d)[2], (*d)[3], (*d)[4]});
  TD_RETURN_IF_ERROR(c.camera.Validate().WithContext(path));
  if ((Rm.transpose() * Rm - Eigen::Matrix3d::Identity()).norm() > 1e-6 || Rm.determinant() < 0) {
    return Status::Error(path + ": cam_from_body.R is not a rotation matrix");
  }
  c.cam_from_body = Rigid3d(Rm, Eigen::Vector3d((*t)[0], (*t)[1], (*t)[2]));
  return c;
}

const char* GpsInsCsvHeader() { return kGpsInsHeader; }
const char* FramesCsvHeader() { return kFramesHeader; }

std::string GpsInsCsvRow(const GpsInsSample& s) {
  char b[256];
  std::snprintf(b, sizeof b, "%.9f,%.10f,%.10f,%.4f,%.9f,%.9f,%.9f,%.5f,%.5f,%.5f", s.timestamp.seconds(), s.position.lat_deg,
                s.position.lon_deg, s.position.height_m, s.roll_rad, s.pitch_rad, s.yaw_rad, s.vel_ned_mps.x(), s.vel_ned_mps.y(),
                s.vel_ned_mps.z());
  return b;
}

std::string FramesCsvRow(const FrameRecord& f) {
  char b[64];
  std::snprintf(b, sizeof b, "%d,%.9f,", f.index, f.timestamp.seconds());
  return b + f.file;
}

Status WriteGpsInsCsv(const std::string& path, const std::vector<GpsInsSample>& samples) {
  std::ofstream out(path);
  out << kGpsInsHeader << "\n";
  for (const auto& s : samples) out << GpsInsCsvRow(s) << "\n";
  out.close();
  return out ? Status::Ok() : Status::Error(path + ": cannot write");
}

namespace {

// The numeric CSV files (gpsins.csv, imu.csv): the header checked, then each
// non-empty line parsed into `columns` finite numbers with a valid time stamp
// first, and handed to `row` with the "PATH: line N" its errors start with.
Status ForEachNumericRow(const std::string& path, const char* header, size_t columns,
                         const std::function<Status(const std::string& at, const std::vector<double>& v)>& row) {
  std::ifstream in(path);
  if (!in) return Status::Error(path + ": cannot open");
  std::string line;
  if (!std::getline(in, line) || Trim(line) != header) {
    return Status::Error(path + ": line 1: header must be '" + std::string(header) + "'");
  }
  std::vector<double> v;
  for (int ln = 2; std::getline(in, line); ++ln) {
    if (Trim(line).empty()) continue;
    const std::string at = path + ": line " + std::to_string(ln);
    if (!ParseDoubles(line, &v) || v.size() != columns) {
      return Status::Error(at + ": expected " + std::to_string(columns) + " finite numbers");
    }
    if (!Timestamp::ValidSeconds(v[0])) return Status::Error(at + ": timestamp out of range");
    TD_RETURN_IF_ERROR(row(at, v));
  }
  return Status::Ok();
}

}  // namespace

StatusOr<std::vector<GpsInsSample>> ReadGpsInsCsv(const std::string& path) {
  std::vector<GpsInsSample> out;
  TD_RETURN_IF_ERROR(ForEachNumericRow(path, kGpsInsHeader, 10, [&](const std::string& at, const std::vector<double>& v) {
    GpsInsSample s;
    s.timestamp = Timestamp::FromSeconds(v[0]);
    s.position = {v[1], v[2], v[3]};
    TD_RETURN_IF_ERROR(ValidateGeodetic(s.position, "position").WithContext(at));
    s.roll_rad = v[4];
    s.pitch_rad = v[5];
    s.yaw_rad = v[6];
    s.vel_ned_mps = {v[7], v[8], v[9]};
    out.push_back(s);
    return Status::Ok();
  }));
  return out;
}

namespace {
constexpr const char* kImuHeader = "timestamp_s,gx_radps,gy_radps,gz_radps,ax_mps2,ay_mps2,az_mps2";
}  // namespace

const char* ImuCsvHeader() { return kImuHeader; }

std::string ImuCsvRow(const ImuSample& s) {
  char b[256];
  std::snprintf(b, sizeof b, "%.9f,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e", s.timestamp.seconds(), s.gyro_radps.x(), s.gyro_radps.y(),
                s.gyro_radps.z(), s.accel_mps2.x(), s.accel_mps2.y(), s.accel_mps2.z());
  return b;
}

Status WriteImuCsv(const std::string& path, const std::vector<ImuSample>& samples) {
  std::ofstream out(path);
  out << kImuHeader << "\n";
  for (const auto& s : samples) out << ImuCsvRow(s) << "\n";
  out.close();
  return out ? Status::Ok() : Status::Error(path + ": cannot write");
}

StatusOr<std::vector<ImuSample>> ReadImuCsv(const std::string& path) {
  std::vector<ImuSample> out;
  TD_RETURN_IF_ERROR(ForEachNumericRow(path, kImuHeader, 7, [&](const std::string& at, const std::vector<double>& v) {
    ImuSample s;
    s.timestamp = Timestamp::FromSeconds(v[0]);
    if (!out.empty() && !(s.timestamp.ns > out.back().timestamp.ns)) {
      return Status::Error(at + ": timestamp not after the previous sample's");
    }
    s.gyro_radps = {v[1], v[2], v[3]};
    s.accel_mps2 = {v[4], v[5], v[6]};
    if (!(s.gyro_radps.cwiseAbs().maxCoeff() < 100 && s.accel_mps2.cwiseAbs().maxCoeff() < 1000)) {
      return Status::Error(at + ": rate beyond 100 rad/s or specific force beyond 1000 m/s^2");
    }
    out.push_back(s);
    return Status::Ok();
  }));
  return out;
}

Status WriteTum(const std::string& path, const std::vector<StampedPose>& poses) {
  std::ofstream out(path);
  for (const auto& p : poses) {
    const Eigen::Quaterniond q = p.world_from_cam.quaternion();
    out << Fmt("%.9f", p.timestamp.seconds()) << " " << Fmt("%.6f", p.world_from_cam.t.x()) << " "
        << Fmt("%.6f", p.world_from_cam.t.y()) << " " << Fmt("%.6f", p.world_from_cam.t.z()) << " "
        << Fmt("%.12f", q.x()) << " " << Fmt("%.12f", q.y()) << " " << Fmt("%.12f", q.z()) << " "
        << Fmt("%.12f", q.w()) << "\n";
  }
  out.close();
  return out ? Status::Ok() : Status::Error(path + ": cannot write");
}

StatusOr<std::vector<StampedPose>> ReadTum(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::Error(path + ": cannot open");
  std::vector<StampedPose> out;
  std::string line;
  for (int ln = 1; std::getline(in, line); ++ln) {
    if (Trim(line).empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    double v[8];
    for (double& x : v) ss >> x;
    if (!ss || !std::all_of(std::begin(v), std::end(v), [](double x) { return std::isfinite(x); })) {
      return Status::Error(path + ": line " + std::to_string(ln) + ": expected 8 finite numbers 't tx ty tz qx qy qz qw'");
    }
    if (!Timestamp::ValidSeconds(v[0])) return Status::Error(path + ": line " + std::to_string(ln) + ": timestamp out of range");
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      return Status::Error(path + ": line " + std::to_string(ln) + ": quaternion is not unit length");
    }
    out.push_back({Timestamp::FromSeconds(v[0]), Rigid3d::FromQuaternion(q, {v[1], v[2], v[3]})});
  }
  return out;
}

StatusOr<std::vector<FrameRecord>> ReadFramesCsv(const std::string& fpath, const std::string& dir) {
  std::ifstream in(fpath);
  if (!in) return Status::Error(fpath + ": cannot open");
  std::string line;
  if (!std::getline(in, line) || Trim(line) != kFramesHeader) {
    return Status::Error(fpath + ": line 1: header must be '" + std::string(kFramesHeader) + "'");
  }
  std::vector<FrameRecord> frames;
  for (int ln = 2; std::getline(in, line); ++ln) {
    if (Trim(line).empty()) continue;
    const size_t a = line.find(','), b = line.find(',', a + 1);
    if (a == std::string::npos || b == std::string::npos) {
      return Status::Error(fpath + ": line " + std::to_string(ln) + ": expected 'index,timestamp_s,file'");
    }
    FrameRecord f;
    char* end = nullptr;
    const std::string idx = line.substr(0, a), ts = line.substr(a + 1, b - a - 1);
    const long long index = std::strtoll(idx.c_str(), &end, 10);
    const bool idx_ok = end != idx.c_str() && *end == '\0' && index >= 0 && index <= INT32_MAX;  // never truncated
    f.index = static_cast<int>(index);
    const double t = std::strtod(ts.c_str(), &end);
    if (!idx_ok || end == ts.c_str() || !Timestamp::ValidSeconds(t)) {
      return Status::Error(fpath + ": line " + std::to_string(ln) + ": bad index or timestamp");
    }
    f.timestamp = Timestamp::FromSeconds(t);
    f.file = Trim(line.substr(b + 1));
    if (!frames.empty() && (f.index <= frames.back().index || f.timestamp <= frames.back().timestamp)) {
      return Status::Error(fpath + ": line " + std::to_string(ln) + ": index and timestamp must increase");
    }
    if (!dir.empty()) {
      if (const Status c = ConfinedToDirectory(dir, f.file); !c.ok()) {
        return Status::Error(fpath + ": line " + std::to_string(ln) + ": " + c.message());
      }
    }
    if (!dir.empty() && !fs::exists(dir + "/" + f.file)) {
      return Status::Error(fpath + ": line " + std::to_string(ln) + ": missing frame file " + f.file);
    }
    frames.push_back(f);
  }
  if (frames.empty()) return Status::Error(fpath + ": no frames");
  return frames;
}

StatusOr<SequenceReader> SequenceReader::Open(const std::string& dir) {
  SequenceReader r;
  r.dir_ = dir;
  if (!fs::is_directory(dir)) return Status::Error(dir + ": not a directory");
  auto cam = ReadCameraYaml(dir + "/camera.yaml");
  if (!cam.ok()) return cam.status();
  r.camera_ = *cam;
  // world.yaml: only the origin is needed here.
  auto world_text = ReadTextFile(dir + "/world.yaml");
  if (!world_text.ok()) return world_text.status();
  try {
    const YAML::Node world = YAML::Load(*world_text);
    const YAML::Node o = world["origin"];
    if (!o || !o.IsMap()) return Status::Error(dir + "/world.yaml: missing origin {lat_deg, lon_deg, height_m}");
    r.origin_ = {o["lat_deg"].as<double>(), o["lon_deg"].as<double>(), o["height_m"].as<double>()};
  } catch (const YAML::Exception& ex) {
    return Status::Error(dir + "/world.yaml: " + ex.what());
  } catch (const std::exception& ex) {
    return Status::Error(dir + "/world.yaml: cannot be read (" + ex.what() + ")");
  }
  TD_RETURN_IF_ERROR(ValidateGeodetic(r.origin_, "origin").WithContext(dir + "/world.yaml"));
  auto frames = ReadFramesCsv(dir + "/frames.csv", dir);
  if (!frames.ok()) return frames.status();
  r.frames_ = std::move(*frames);
  auto g = ReadGpsInsCsv(dir + "/gpsins.csv");
  if (!g.ok()) return g.status();
  r.gpsins_ = std::move(*g);
  if (fs::exists(dir + "/imu.csv")) {
    auto imu = ReadImuCsv(dir + "/imu.csv");
    if (!imu.ok()) return imu.status();
    r.imu_ = std::move(*imu);
  }
  if (fs::exists(dir + "/truth/poses.tum")) {
    auto p = ReadTum(dir + "/truth/poses.tum");
    if (!p.ok()) return p.status();
    if (p->size() != r.frames_.size()) {
      return Status::Error(dir + "/truth/poses.tum: has " + std::to_string(p->size()) + " poses for " +
                           std::to_string(r.frames_.size()) + " frames");
    }
    r.truth_poses_ = std::move(*p);
  }
  return r;
}

StatusOr<Frame> SequenceReader::ReadFrame(size_t k, bool check_size) const {
  if (k >= frames_.size()) return Status::Error("frame " + std::to_string(k) + " is out of range");
  const std::string path = dir_ + "/" + frames_[k].file;
  Frame f;
  f.sequence = static_cast<uint64_t>(frames_[k].index);
  f.timestamp = frames_[k].timestamp;
  // The size from the header first: at most 4x the camera's pixels is decoded
  // (anything larger is refused unread), and a format with no readable header is not a frame.
  const auto size = HeaderSize(path);
  if (!size) return Status::Error(path + ": not a PNG, PNM, TIFF or JPEG image, or its header is damaged");
  const int64_t cw = camera_.camera.width(), ch = camera_.camera.height();
  if (size->first <= 0 || size->second <= 0 || size->first * size->second > 4 * cw * ch) {
    return Status::Error(path + ": image is " + std::to_string(size->first) + "x" + std::to_string(size->second) + ", expected " +
                         std::to_string(cw) + "x" + std::to_string(ch) + " (not decoded)");
  }
  f.image = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (f.image.empty()) return Status::Error(path + ": cannot read image");
  if (!check_size) return f;
  TD_RETURN_IF_ERROR(ValidateMonoImage(f.image, camera_.camera.width(), camera_.camera.height()).WithContext(path));
  return f;
}

StatusOr<cv::Mat> SequenceReader::ReadTruthDepth(size_t k) const {
  if (k >= frames_.size()) return Status::Error("frame " + std::to_string(k) + " is out of range");
  char name[64];
  std::snprintf(name, sizeof(name), "/truth/depth/%06d.tiff", frames_[k].index);
  const std::string path = dir_ + name;
  cv::Mat d = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (d.empty() || d.type() != CV_32FC1 || d.cols != camera_.camera.width() || d.rows != camera_.camera.height()) {
    return Status::Error(path + ": missing or not a float32 depth image of the camera's size");
  }
  return d;
}

// ---------------------------------------------------------------- writer

StatusOr<SequenceWriter> SequenceWriter::Begin(const std::string& dir, bool overwrite) {
  std::error_code ec;
  const fs::path target = fs::absolute(dir, ec);
  if (fs::exists(target) && !overwrite) {
    return Status::Error(dir + ": already exists (pass --overwrite to replace it)");
  }
  const fs::path parent = target.parent_path();
  if (!fs::is_directory(parent)) {
    fs::create_directories(parent, ec);
    if (ec) return Status::Error(dir + ": cannot create parent directory: " + ec.message());
  }
  std::random_device rd;
  SequenceWriter w;
  w.dir_ = target.string();
  w.overwrite_ = overwrite;
  std::string tmp_name = ".";
  tmp_name += target.filename().string();
  tmp_name += ".tmp-" + std::to_string(rd());
  w.tmp_ = (parent / tmp_name).string();
  for (const char* sub : {"", "/frames", "/truth", "/truth/depth"}) {
    fs::create_directories(w.tmp_ + sub, ec);
    if (ec) return Status::Error(dir + ": output directory is not writable (" + ec.message() + ")");
  }
  return w;
}

SequenceWriter::SequenceWriter(SequenceWriter&& o) noexcept
    : dir_(std::move(o.dir_)), tmp_(std::move(o.tmp_)), overwrite_(o.overwrite_), committed_(o.committed_),
      frames_(std::move(o.frames_)), poses_(std::move(o.poses_)) {
  o.committed_ = true;  // the moved-from writer owns nothing
  o.tmp_.clear();
}

SequenceWriter::~SequenceWriter() {
  if (!committed_ && !tmp_.empty()) {
    std::error_code ec;
    fs::remove_all(tmp_, ec);
  }
}

Status SequenceWriter::WriteText(const std::string& rel, const std::string& text) {
  std::ofstream out(PathFor(rel));
  out << text;
  out.close();
  return out ? Status::Ok() : Status::Error(PathFor(rel) + ": cannot write");
}

Status SequenceWriter::WriteCamera(const SequenceCamera& camera) {
  return WriteCameraYaml(PathFor("camera.yaml"), camera);
}

Status SequenceWriter::AddFrame(int index, Timestamp t, const cv::Mat& image, const cv::Mat* depth,
                                const Rigid3d* world_from_cam, const Timestamp* truth_t) {
  TD_RETURN_IF_ERROR(ValidateMonoImage(image));
  char name[64];
  std::snprintf(name, sizeof(name), "frames/%06d.png", index);
  if (!cv::imwrite(PathFor(name), image)) return Status::Error(PathFor(name) + ": cannot write");
  frames_.push_back({index, t, name});
  if (depth) {
    std::snprintf(name, sizeof(name), "truth/depth/%06d.tiff", index);
    if (!cv::imwrite(PathFor(name), *depth)) return Status::Error(PathFor(name) + ": cannot write");
  }
  if (world_from_cam) poses_.push_back({truth_t ? *truth_t : t, *world_from_cam});
  return Status::Ok();
}

Status SequenceWriter::WriteGpsIns(const std::vector<GpsInsSample>& samples) {
  return WriteGpsInsCsv(PathFor("gpsins.csv"), samples);
}

Status SequenceWriter::WriteImu(const std::vector<ImuSample>& samples) { return WriteImuCsv(PathFor("imu.csv"), samples); }

Status SequenceWriter::Commit() {
  {
    std::ofstream out(PathFor("frames.csv"));
    out << kFramesHeader << "\n";
    for (const auto& f : frames_) out << FramesCsvRow(f) << "\n";
    out.close();
    if (!out) return Status::Error(PathFor("frames.csv") + ": cannot write");
  }
  std::error_code ec;
  if (!poses_.empty()) {
    TD_RETURN_IF_ERROR(WriteTum(PathFor("truth/poses.tum"), poses_));
  } else if (fs::is_empty(PathFor("truth/depth"), ec) && !fs::exists(PathFor("truth/dem.tif"))) {
    fs::remove_all(PathFor("truth"), ec);  // a real recording has no truth/
  }
  if (fs::exists(dir_)) {
    if (!overwrite_) return Status::Error(dir_ + ": appeared while writing; not replaced");
    fs::remove_all(dir_, ec);
    if (ec) return Status::Error(dir_ + ": cannot replace: " + ec.message());
  }
  fs::rename(tmp_, dir_, ec);
  if (ec) return Status::Error(dir_ + ": cannot move the finished sequence into place: " + ec.message());
  committed_ = true;
  return Status::Ok();
}

}  // namespace touchdown
