#pragma once
// Flight recording (issue 8, DESIGN §4): the raw frames and GPS/INS of a
// live run written as a sequence directory that `touchdown replay` reads.
// Written as it goes, on its own thread, so a run that is killed leaves a
// valid sequence of everything recorded so far: a frame's row in frames.csv
// is appended (and flushed) only after its PNG is complete, GPS/INS rows as
// they arrive. A full queue (disk slower than the camera) drops frames,
// counted; a write error stops the recording (reported), never the caller.
// IMU samples (when the link gives them) go to imu.csv, created with the first.

#include <condition_variable>
#include <cstdio>
#include <deque>
#include <memory>
#include <optional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "modules/capture/sequence.h"

namespace touchdown {

class SequenceRecorder {
 public:
  struct Counters {
    uint64_t frames = 0, gpsins = 0, dropped = 0, imu = 0;
  };
  // Creates `dir` (it must not exist, or be empty) with camera.yaml,
  // world.yaml (the origin) and the CSV headers.
  static StatusOr<std::unique_ptr<SequenceRecorder>> Start(const std::string& dir, const SequenceCamera& camera,
                                                           const Geodetic& origin, size_t queue_frames = 32);
  ~SequenceRecorder();  // writes what is queued, then closes

  // Thread-safe; never blocks on the disk. Frames must come in increasing
  // sequence and time (the camera's order).
  void AddFrame(const Frame& frame);
  void AddGpsIns(const GpsInsSample& sample);
  void AddImu(const ImuSample& sample);

  // Blocks until everything added so far is on disk (or recording failed).
  void Flush();
  Counters counters() const;
  // OK, or the first write error (after which nothing more is recorded).
  Status status() const;
  const std::string& dir() const { return dir_; }

 private:
  SequenceRecorder() = default;
  void Loop();

  std::string dir_;
  size_t queue_frames_ = 32;
  std::FILE* frames_csv_ = nullptr;
  std::FILE* gpsins_csv_ = nullptr;
  std::FILE* imu_csv_ = nullptr;  // opened with the first IMU sample
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::condition_variable idle_cv_;  // Loop -> Flush: a batch is written
  bool writing_ = false;             // Loop holds a batch outside the lock
  std::deque<Frame> frames_;
  std::vector<GpsInsSample> gpsins_;
  std::vector<ImuSample> imu_;
  bool stop_ = false;
  Counters counters_;
  Status status_;
  std::thread thread_;
};

}  // namespace touchdown
