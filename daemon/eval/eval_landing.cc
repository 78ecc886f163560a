#include "daemon/eval/eval_landing.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "daemon/eval/eval_common.h"
#include "daemon/mission/mission_support.h"
#include "daemon/mission/landing_truth.h"
#include "daemon/mission/report.h"
#include "map/export.h"
#include "map/snapshot.h"
#include "modules/capture/sequence.h"
#include "modules/depth/depth_mapper.h"
#include "daemon/options/world_config.h"
#include "sim/georaster.h"
#include "sim/safe_mask.h"

namespace touchdown {
namespace fs = std::filesystem;

Status EvalLandingOptions::Validate() const {
  TD_RETURN_IF_ERROR(map.Validate());
  TD_RETURN_IF_ERROR(landing.Validate());
  if (points != "depth" && points != "truth") return Status::Error("--points must be depth or truth, got '" + points + "'");
  if (!(truth_rel_sigma > 0)) return Status::Error("truth_rel_sigma must be > 0" + Got(truth_rel_sigma));
  if (frames_per_reference < 2 || reference_stride < 1) return Status::Error("bad reference schedule");
  return Status::Ok();
}

Status RunEvalLanding(const EvalLandingOptions& o, const std::function<void(int, int)>& progress,
                      LandingTruthSummary* summary) {
  TD_RETURN_IF_ERROR(o.Validate());
  auto in = OpenEvalSequence(o.sequence_dir, o.poses, o.out_dir);
  if (!in.ok()) return in.status();
  const SequenceReader& seq = in->seq;
  const std::vector<Rigid3d>& poses = in->poses;
  const PinholeCamera& cam = seq.camera().camera;
  const int F = static_cast<int>(seq.frames().size());
  const LocalFrame frame(seq.origin());

  map::ElevationMap m(o.map);
  map::LandingScorer scorer(m, o.landing);
  double insert_s = 0, sigma_sum = 0;
  size_t points = 0, sigma_n = 0, cells_reset = 0, edge_points = 0, batches = 0;
  map::AlignmentCounters alignment;
  auto insert = [&](PointBatch b, double t) -> Status {
    const map::Alignment al = map::FitAlignment(m, b, o.align);
    alignment.Count(al);
    alignment.tilt_sigma_used_deg = alignment.tilt_sigma_deg(o.align);
    scorer.SetPoseTiltSigma(alignment.tilt_sigma_used_deg);  // the slope sigma's pose term, as the pipeline's
    if (al.outcome == map::Alignment::Outcome::kRefused) return Status::Ok();
    map::ApplyAlignment(al, &b);
    for (const TerrainPoint& p : b.points)
      if (!p.edge && p.var_z > 0 && std::isfinite(p.var_z)) {
        sigma_sum += std::sqrt(p.var_z);
        ++sigma_n;
      }
    const auto t0 = std::chrono::steady_clock::now();
    auto st = m.Insert(b, t);
    if (!st.ok()) return st.status();
    scorer.Update(*st);
    insert_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    points += st->points_used;
    cells_reset += st->cells_reset;
    edge_points += st->edge_points;
    ++batches;
    return Status::Ok();
  };
  std::vector<Eigen::Vector2d> track;
  for (const Rigid3d& p : poses) track.emplace_back(p.t.head<2>());

  if (o.points == "truth") {
    if (!seq.has_truth()) return Status::Error(o.sequence_dir + ": --points truth needs truth/depth");
    std::mt19937_64 rng(1);
    std::normal_distribution<double> n01(0, 1);
    for (int k = 0; k < F; k += 10) {
      auto d = seq.ReadTruthDepth(k);
      if (!d.ok()) return d.status();
      auto img = LoadUndistortedFrame(seq, k);
      if (!img.ok()) return img.status();
      PointBatch b;
      for (int v = 0; v < d->rows; v += 2)
        for (int u = 0; u < d->cols; u += 2) {
          const float z = d->at<float>(v, u);
          if (!std::isfinite(z)) continue;
          const double sz = o.truth_rel_sigma * z;
          const Eigen::Vector3d X = poses[k] * (cam.Unproject({double(u), double(v)}) * z);
          TerrainPoint p;
          p.xyz = Eigen::Vector3d(X.x(), X.y(), X.z() + sz * n01(rng)).cast<float>();
          p.var_z = static_cast<float>(sz * sz);
          p.footprint_m = static_cast<float>(z / std::sqrt(cam.K()(0, 0) * cam.K()(1, 1)));  // one pixel (a point sample)
          p.appearance = static_cast<float>(img->at<uint8_t>(v, u) / 255.0);
          b.points.push_back(p);
        }
      TD_RETURN_IF_ERROR(insert(b, seq.frames()[k].timestamp.seconds()));
      if (progress) progress(k + 1, F);
    }
  } else {
    depth::DepthMapper::Options dopt;
    dopt.max_frames_per_reference = o.frames_per_reference;
    dopt.reference_stride = o.reference_stride;
    dopt.filter.max_rel_sigma = o.depth_max_rel_sigma;
    depth::DepthMapper mapper(cam.K(), cam.width(), cam.height(), dopt);
    std::optional<double> ground;
    for (int k = 0; k < F; ++k) {
      auto img = LoadUndistortedFrame(seq, k);
      if (!img.ok()) return img.status();
      if (k == 0) {  // first reference plane: a plane sweep against a later frame
        const int j = std::min(F - 1, std::max(1, o.frames_per_reference / 4));
        auto other = LoadUndistortedFrame(seq, j);
        if (!other.ok()) return other.status();
        auto gz = depth::GroundHeightByPlaneSweep(*img, poses[0], *other, poses[j], cam.K());
        if (!gz.ok()) return gz.status();
        ground = *gz;
      }
      Frame f;
      f.sequence = static_cast<uint64_t>(seq.frames()[k].index);
      f.timestamp = seq.frames()[k].timestamp;
      f.image = *img;
      auto r = mapper.AddFrame(f, poses[k], {}, k == 0 ? ground : std::nullopt);
      if (!r.ok()) return r.status();
      for (auto& b : r->batches) TD_RETURN_IF_ERROR(insert(std::move(b), f.timestamp.seconds()));
      if (progress) progress(k + 1, F);
    }
    for (const auto& b : mapper.Flush()) TD_RETURN_IF_ERROR(insert(b, seq.frames().back().timestamp.seconds()));
  }

  // Outputs.
  TD_RETURN_IF_ERROR(map::SaveSnapshot(o.out_dir + "/map.tdmap", m, seq.origin()));
  auto rr = map::Rasterise(m, scorer, {});
  if (!rr.ok()) return rr.status();
  const map::MapRaster& raster = *rr;
  TD_RETURN_IF_ERROR(map::WriteMapGeoTiff(o.out_dir + "/map.tif", raster, frame));
  TD_RETURN_IF_ERROR(map::WriteMapPng(o.out_dir + "/map.png", raster, track));
  TD_RETURN_IF_ERROR(map::WriteCandidatesJson(o.out_dir + "/candidates.json", m, scorer, frame));

  Json j;
  j.BeginObject();
  j.Key("points").Value(o.points).Key("poses").Value(o.poses);
  j.Key("blocks").Value(static_cast<int>(m.block_count()));
  j.Key("candidates").Value(static_cast<int>(scorer.candidate_count()));
  j.Key("insert_points_per_s").Value(insert_s > 0 ? points / insert_s : NAN);
  j.Key("points_inserted").Value(static_cast<double>(points));
  j.Key("batches").Value(static_cast<double>(batches));
  j.Key("cells_reset").Value(static_cast<double>(cells_reset));  // gross conflicts (finest level)
  WriteAlignment(j, alignment);
  j.Key("edge_points").Value(static_cast<double>(edge_points));  // height-discontinuity points (obstacle evidence)
  j.Key("input_mean_sigma_z_m").Value(sigma_n ? sigma_sum / sigma_n : NAN);
  // Coverage: known cells over the cells of the blocks that exist (chosen level).
  double known = 0, total = 0;
  for (const map::Block* b : m.Blocks()) {
    known += b->levels[b->chosen_level].Stats().known;
    total += b->levels[b->chosen_level].Stats().total;
  }
  j.Key("coverage").Value(total > 0 ? known / total : 0.0);
  if (seq.has_truth()) {
    LandingTruthSummary local;
    LandingTruthSummary* s = summary ? summary : &local;
    TD_RETURN_IF_ERROR(WriteLandingTruthMetrics(seq, m, scorer, o.map, o.landing, &j, s, &raster));
    TD_RETURN_IF_ERROR(WriteSiteComparisonsCsv(o.out_dir + "/sites.csv", s->sites));
  } else {
    j.Key("note").Value(std::string("sequence has no truth/: landing metrics not computed"));
  }
  j.EndObject();
  std::ofstream(o.out_dir + "/report.json") << j.str() << "\n";
  return Status::Ok();
}

}  // namespace touchdown
