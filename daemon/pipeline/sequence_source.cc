#include "daemon/pipeline/sequence_source.h"

#include <algorithm>

namespace touchdown {

SequenceSource::SequenceSource(const SequenceReader& seq) : seq_(seq), gps_(seq.gpsins()), imu_(seq.imu()) {
  std::stable_sort(gps_.begin(), gps_.end(), [](const GpsInsSample& a, const GpsInsSample& b) { return a.timestamp < b.timestamp; });
  std::stable_sort(imu_.begin(), imu_.end(), [](const ImuSample& a, const ImuSample& b) { return a.timestamp < b.timestamp; });
}

StatusOr<std::optional<SourceItem>> SequenceSource::Next() {
  if (next_frame_ >= seq_.frames().size()) return std::optional<SourceItem>();
  const size_t k = next_frame_++;
  auto f = seq_.ReadFrame(k, /*check_size=*/false);
  SourceItem item;
  if (f.ok()) {
    item.frame = std::move(*f);
  } else {  // one bad file costs that frame: the pipeline skips and counts it
    item.frame.sequence = static_cast<uint64_t>(seq_.frames()[k].index);
    item.frame.timestamp = seq_.frames()[k].timestamp;
    item.unreadable = f.status().message();
  }
  const bool last = next_frame_ == seq_.frames().size();
  for (; next_gps_ < gps_.size() && (last || gps_[next_gps_].timestamp <= item.frame.timestamp); ++next_gps_) {
    item.gps.push_back(gps_[next_gps_]);
  }
  for (; next_imu_ < imu_.size() && (last || imu_[next_imu_].timestamp <= item.frame.timestamp); ++next_imu_) {
    item.imu.push_back(imu_[next_imu_]);
  }
  if (seq_.has_truth() && k < seq_.truth_poses().size()) item.truth_world_from_cam = seq_.truth_poses()[k].world_from_cam;
  return std::optional<SourceItem>(std::move(item));
}

}  // namespace touchdown
