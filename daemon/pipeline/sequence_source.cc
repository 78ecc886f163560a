#include "daemon/pipeline/sequence_source.h"

#include <algorithm>

namespace touchdown {

SequenceSource::SequenceSource(const SequenceReader& seq) : seq_(seq), gps_(seq.gpsins()) {
  std::stable_sort(gps_.begin(), gps_.end(), [](const GpsInsSample& a, const GpsInsSample& b) { return a.timestamp < b.timestamp; });
}

StatusOr<std::optional<SourceItem>> SequenceSource::Next() {
  if (next_frame_ >= seq_.frames().size()) return std::optional<SourceItem>();
  const size_t k = next_frame_++;
  auto f = seq_.ReadFrame(k);
  if (!f.ok()) return f.status();
  SourceItem item;
  item.frame = std::move(*f);
  const bool last = next_frame_ == seq_.frames().size();
  for (; next_gps_ < gps_.size() && (last || gps_[next_gps_].timestamp <= item.frame.timestamp); ++next_gps_) {
    item.gps.push_back(gps_[next_gps_]);
  }
  if (seq_.has_truth() && k < seq_.truth_poses().size()) item.truth_world_from_cam = seq_.truth_poses()[k].world_from_cam;
  return std::optional<SourceItem>(std::move(item));
}

}  // namespace touchdown
