#include "daemon/eval/eval_common.h"

#include "modules/capture/undistort.h"
#include "modules/common/files.h"

#include <algorithm>
#include <cmath>

namespace touchdown {

StatusOr<EvalSequence> OpenEvalSequence(const std::string& sequence_dir, const std::string& poses, const std::string& out_dir) {
  auto seq = SequenceReader::Open(sequence_dir);
  if (!seq.ok()) return seq.status();
  EvalSequence e{std::move(*seq), {}};
  if (!poses.empty()) {
    auto p = LoadPoses(e.seq, poses);
    if (!p.ok()) return p.status();
    e.poses = std::move(*p);
  }
  TD_RETURN_IF_ERROR(CreateDirectories(out_dir));
  return e;
}

StatusOr<std::vector<Rigid3d>> LoadPoses(const SequenceReader& seq, const std::string& spec) {
  const size_t F = seq.frames().size();
  std::vector<Rigid3d> poses(F);
  if (spec == "truth") {
    if (!seq.has_truth()) return Status::Error(seq.dir() + ": --poses truth needs truth/poses.tum");
    for (size_t k = 0; k < F; ++k) poses[k] = seq.truth_poses()[k].world_from_cam;
    return poses;
  }
  auto tum = ReadTum(spec);
  if (!tum.ok()) return tum.status();
  for (size_t k = 0; k < F; ++k) {
    const Timestamp t = seq.frames()[k].timestamp;
    const auto it = std::min_element(tum->begin(), tum->end(), [&](const StampedPose& a, const StampedPose& b) {
      return std::abs(a.timestamp - t) < std::abs(b.timestamp - t);
    });
    if (it == tum->end() || std::abs(it->timestamp - t) > 1e-3) {
      return Status::Error(spec + ": no pose within 1 ms of frame " + std::to_string(seq.frames()[k].index));
    }
    poses[k] = it->world_from_cam;
  }
  return poses;
}

StatusOr<cv::Mat> LoadUndistortedFrame(const SequenceReader& seq, size_t k) {
  auto f = seq.ReadFrame(k);
  if (!f.ok()) return f.status();
  return UndistortImage(f->image, seq.camera().camera);
}

}  // namespace touchdown
