#pragma once
// The sequence directory (DESIGN §4; exact format in README "Sequence
// format"): what `touchdown render` writes, what replay reads, and what the
// daemon records in flight (without truth/).
//
//   world.yaml  camera.yaml  frames.csv  frames/NNNNNN.png  gpsins.csv
//   truth/poses.tum  truth/depth/NNNNNN.tiff  truth/dem.tif  truth/safe_mask.tif

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/image.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"

namespace touchdown {

struct SequenceCamera {
  PinholeCamera camera;
  Rigid3d cam_from_body;  // body = forward-right-down
};

struct FrameRecord {
  int index = 0;
  Timestamp timestamp;
  std::string file;  // relative to the sequence directory
};

struct StampedPose {
  Timestamp timestamp;
  Rigid3d world_from_cam;
};

// camera.yaml: width, height, K (9 numbers row-major), distortion (k1 k2 p1
// p2 k3), cam_from_body {R: 9 numbers row-major, t: 3 numbers}.
Status WriteCameraYaml(const std::string& path, const SequenceCamera& camera);
StatusOr<SequenceCamera> ReadCameraYaml(const std::string& path);

// gpsins.csv: timestamp_s,lat_deg,lon_deg,height_m,roll_rad,pitch_rad,yaw_rad,vn_mps,ve_mps,vd_mps
Status WriteGpsInsCsv(const std::string& path, const std::vector<GpsInsSample>& samples);
// Rows are returned in file order (out-of-order stamps are for stamping to
// handle); a malformed line is an error naming its line number.
StatusOr<std::vector<GpsInsSample>> ReadGpsInsCsv(const std::string& path);

// imu.csv (optional, issue 27): timestamp_s,gx_radps,gy_radps,gz_radps,ax_mps2,ay_mps2,az_mps2
// in the body's forward-right-down axes (specific force: at rest and level
// az = -9.81), time stamps strictly increasing. A malformed line, a
// non-finite value or a stamp out of order is an error naming its line.
Status WriteImuCsv(const std::string& path, const std::vector<ImuSample>& samples);
StatusOr<std::vector<ImuSample>> ReadImuCsv(const std::string& path);

// One row of gpsins.csv / frames.csv (no newline), and their header lines.
std::string GpsInsCsvRow(const GpsInsSample& sample);
std::string FramesCsvRow(const FrameRecord& frame);
std::string ImuCsvRow(const ImuSample& sample);
const char* GpsInsCsvHeader();
const char* ImuCsvHeader();
const char* FramesCsvHeader();

// frames.csv: index,timestamp_s,file with index and time strictly increasing;
// when `dir` is given every file must exist under it. Errors name the line.
StatusOr<std::vector<FrameRecord>> ReadFramesCsv(const std::string& path, const std::string& dir = "");

// TUM trajectory: "t tx ty tz qx qy qz qw" per line, world_from_cam.
Status WriteTum(const std::string& path, const std::vector<StampedPose>& poses);
StatusOr<std::vector<StampedPose>> ReadTum(const std::string& path);

class SequenceReader {
 public:
  // Reads and validates everything but the images: camera.yaml, frames.csv
  // (every listed file must exist), gpsins.csv, imu.csv when it exists,
  // world.yaml's origin, and truth/poses.tum when truth/ exists.
  static StatusOr<SequenceReader> Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const SequenceCamera& camera() const { return camera_; }
  const Geodetic& origin() const { return origin_; }
  const std::vector<FrameRecord>& frames() const { return frames_; }
  // Mean interval between the first `n` frames' time stamps (n = 0: all); 0 with fewer than two.
  double mean_frame_interval_s(size_t n = 0) const {
    if (n == 0 || n > frames_.size()) n = frames_.size();
    return n > 1 ? (frames_[n - 1].timestamp.seconds() - frames_[0].timestamp.seconds()) / static_cast<double>(n - 1) : 0;
  }
  const std::vector<GpsInsSample>& gpsins() const { return gpsins_; }
  // imu.csv's samples; empty when the sequence has none.
  const std::vector<ImuSample>& imu() const { return imu_; }
  bool has_truth() const { return !truth_poses_.empty(); }
  const std::vector<StampedPose>& truth_poses() const { return truth_poses_; }

  // Frame k (0-based position in frames.csv), checked to be mono 8/16-bit of the camera's size.
  // check_size = false: an image of another size or format is returned as it
  // is (the pipeline skips and counts it by cause); unreadable is an error either way.
  StatusOr<Frame> ReadFrame(size_t k, bool check_size = true) const;
  // truth/depth for frame k (CV_32FC1, metres; NaN where no ground).
  StatusOr<cv::Mat> ReadTruthDepth(size_t k) const;
  std::string TruthPath(const std::string& name) const { return dir_ + "/truth/" + name; }

 private:
  std::string dir_;
  SequenceCamera camera_;
  Geodetic origin_;
  std::vector<FrameRecord> frames_;
  std::vector<GpsInsSample> gpsins_;
  std::vector<ImuSample> imu_;
  std::vector<StampedPose> truth_poses_;
};

// Writes a sequence into a temporary sibling directory and renames it into
// place on Commit, so a failed run never leaves a directory that looks
// complete. An uncommitted writer removes its temporary directory.
class SequenceWriter {
 public:
  // `overwrite`: replace an existing `dir` on Commit; otherwise an existing
  // `dir` is an error (reported here, before any work).
  static StatusOr<SequenceWriter> Begin(const std::string& dir, bool overwrite);
  SequenceWriter(SequenceWriter&& other) noexcept;
  SequenceWriter& operator=(SequenceWriter&&) = delete;
  ~SequenceWriter();

  Status WriteText(const std::string& relative_path, const std::string& text);
  Status WriteCamera(const SequenceCamera& camera);
  // Adds frames/NNNNNN.png and, when given, truth/depth/NNNNNN.tiff and the truth pose. `t` is
  // the frame's stamp (frames.csv); the truth pose is stamped `truth_t` when given (the true
  // time, where the camera's clock is off: sim/gpsins.h camera_time_offset_s), else `t`.
  Status AddFrame(int index, Timestamp t, const cv::Mat& image, const cv::Mat* depth,
                  const Rigid3d* world_from_cam, const Timestamp* truth_t = nullptr);
  Status WriteGpsIns(const std::vector<GpsInsSample>& samples);
  Status WriteImu(const std::vector<ImuSample>& samples);
  // Absolute path inside the temporary directory (for truth rasters).
  std::string PathFor(const std::string& relative_path) const { return tmp_ + "/" + relative_path; }
  // Writes frames.csv and truth/poses.tum, then renames into place.
  Status Commit();

 private:
  SequenceWriter() = default;
  std::string dir_, tmp_;
  bool overwrite_ = false, committed_ = false;
  std::vector<FrameRecord> frames_;
  std::vector<StampedPose> poses_;
};

}  // namespace touchdown
