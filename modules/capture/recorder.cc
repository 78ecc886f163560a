#include "modules/capture/recorder.h"

#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

namespace touchdown {
namespace fs = std::filesystem;

StatusOr<std::unique_ptr<SequenceRecorder>> SequenceRecorder::Start(const std::string& dir, const SequenceCamera& camera,
                                                                    const Geodetic& origin, size_t queue_frames) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_empty(dir, ec)) {
    return Status::Error("record " + dir + ": exists and is not empty (recordings are never overwritten)");
  }
  fs::create_directories(dir + "/frames", ec);
  if (ec) return Status::Error("record " + dir + ": cannot create (" + ec.message() + ")");
  TD_RETURN_IF_ERROR(WriteCameraYaml(dir + "/camera.yaml", camera).WithContext("record"));
  {
    std::ofstream w(dir + "/world.yaml");
    char line[256];
    std::snprintf(line, sizeof line, "# recorded by touchdownd (flight)\norigin: {lat_deg: %.10f, lon_deg: %.10f, height_m: %.4f}\n",
                  origin.lat_deg, origin.lon_deg, origin.height_m);
    w << line;
    if (!w) return Status::Error("record " + dir + "/world.yaml: cannot write");
  }
  std::unique_ptr<SequenceRecorder> r(new SequenceRecorder());
  r->dir_ = dir;
  r->queue_frames_ = std::max<size_t>(1, queue_frames);
  r->frames_csv_ = std::fopen((dir + "/frames.csv").c_str(), "w");
  r->gpsins_csv_ = std::fopen((dir + "/gpsins.csv").c_str(), "w");
  if (!r->frames_csv_ || !r->gpsins_csv_) return Status::Error("record " + dir + ": cannot create the CSV files");
  std::fprintf(r->frames_csv_, "%s\n", FramesCsvHeader());
  std::fprintf(r->gpsins_csv_, "%s\n", GpsInsCsvHeader());
  std::fflush(r->frames_csv_);
  std::fflush(r->gpsins_csv_);
  r->thread_ = std::thread([p = r.get()] { p->Loop(); });
  return r;
}

SequenceRecorder::~SequenceRecorder() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (frames_csv_) std::fclose(frames_csv_);
  if (gpsins_csv_) std::fclose(gpsins_csv_);
  if (imu_csv_) std::fclose(imu_csv_);
}

void SequenceRecorder::AddFrame(const Frame& frame) {
  {
    std::lock_guard lock(mutex_);
    if (!status_.ok()) return;
    if (frames_.size() >= queue_frames_) {
      ++counters_.dropped;
      return;
    }
    frames_.push_back(frame);
  }
  cv_.notify_one();
}

void SequenceRecorder::AddGpsIns(const GpsInsSample& sample) {
  {
    std::lock_guard lock(mutex_);
    if (!status_.ok()) return;
    gpsins_.push_back(sample);
  }
  cv_.notify_one();
}

void SequenceRecorder::AddImu(const ImuSample& sample) {
  {
    std::lock_guard lock(mutex_);
    if (!status_.ok()) return;
    imu_.push_back(sample);
  }
  cv_.notify_one();
}

SequenceRecorder::Counters SequenceRecorder::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

Status SequenceRecorder::status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

void SequenceRecorder::Loop() {
  std::unique_lock lock(mutex_);
  while (true) {
    cv_.wait(lock, [&] { return stop_ || !frames_.empty() || !gpsins_.empty() || !imu_.empty(); });
    if (frames_.empty() && gpsins_.empty() && imu_.empty()) {
      if (stop_) return;
      continue;
    }
    std::vector<GpsInsSample> gps;
    gps.swap(gpsins_);
    std::vector<ImuSample> imu;
    imu.swap(imu_);
    std::optional<Frame> frame;
    if (!frames_.empty()) {
      frame = std::move(frames_.front());
      frames_.pop_front();
    }
    writing_ = true;
    lock.unlock();
    Status s;
    for (const auto& g : gps) std::fprintf(gpsins_csv_, "%s\n", GpsInsCsvRow(g).c_str());
    if (!gps.empty() && (std::fflush(gpsins_csv_) != 0 || std::ferror(gpsins_csv_))) s = Status::Error("record " + dir_ + "/gpsins.csv: write failed");
    if (s.ok() && !imu.empty()) {
      if (!imu_csv_ && (imu_csv_ = std::fopen((dir_ + "/imu.csv").c_str(), "w"))) std::fprintf(imu_csv_, "%s\n", ImuCsvHeader());
      if (!imu_csv_) {
        s = Status::Error("record " + dir_ + "/imu.csv: cannot create");
      } else {
        for (const auto& m : imu) std::fprintf(imu_csv_, "%s\n", ImuCsvRow(m).c_str());
        if (std::fflush(imu_csv_) != 0 || std::ferror(imu_csv_)) s = Status::Error("record " + dir_ + "/imu.csv: write failed");
      }
    }
    if (s.ok() && frame) {
      char name[32];
      std::snprintf(name, sizeof name, "frames/%06llu.png", static_cast<unsigned long long>(frame->sequence));
      bool ok = false;
      try {
        ok = cv::imwrite(dir_ + "/" + name, frame->image);
      } catch (const cv::Exception&) {
        ok = false;
      }
      if (!ok) {
        s = Status::Error("record " + dir_ + "/" + name + ": write failed");
      } else {
        FrameRecord rec{static_cast<int>(frame->sequence), frame->timestamp, name};
        std::fprintf(frames_csv_, "%s\n", FramesCsvRow(rec).c_str());
        if (std::fflush(frames_csv_) != 0 || std::ferror(frames_csv_)) s = Status::Error("record " + dir_ + "/frames.csv: write failed");
      }
    }
    lock.lock();
    writing_ = false;
    if (!s.ok()) {
      status_ = s;
      frames_.clear();
      gpsins_.clear();
      idle_cv_.notify_all();
      return;
    }
    counters_.gpsins += gps.size();
    counters_.imu += imu.size();
    if (frame) ++counters_.frames;
    idle_cv_.notify_all();
  }
}

void SequenceRecorder::Flush() {
  std::unique_lock lock(mutex_);
  idle_cv_.wait(lock, [&] { return !status_.ok() || (frames_.empty() && gpsins_.empty() && !writing_); });
}

}  // namespace touchdown
