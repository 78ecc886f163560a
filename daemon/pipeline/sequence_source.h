#pragma once
// A recorded sequence (modules/capture/sequence.h) as the pipeline's frame
// source: `touchdown replay`, touchdownd's replay mode and the tests.

#include <optional>
#include <vector>

#include "daemon/pipeline/pipeline.h"
#include "modules/capture/sequence.h"

namespace touchdown {

// A sequence directory as a frame source: frame k with the GPS/INS (and IMU)
// samples stamped up to its time (the rest after the last frame), and its truth pose.
class SequenceSource final : public FrameSource {
 public:
  explicit SequenceSource(const SequenceReader& seq);
  StatusOr<std::optional<SourceItem>> Next() override;
  size_t size_hint() const override { return seq_.frames().size(); }
  double frame_interval_s() const override { return seq_.mean_frame_interval_s(); }

 private:
  const SequenceReader& seq_;
  std::vector<GpsInsSample> gps_;  // in time order
  std::vector<ImuSample> imu_;     // the sequence's imu.csv, in time order (empty without one)
  size_t next_frame_ = 0, next_gps_ = 0, next_imu_ = 0;
};

}  // namespace touchdown
