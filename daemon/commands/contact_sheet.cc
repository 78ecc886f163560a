#include "daemon/commands/commands.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <unistd.h>
#include <vector>

#include "daemon/commands/cli_args.h"
#include "daemon/eval/eval_depth.h"
#include "daemon/eval/eval_landing.h"
#include "daemon/options/world_config.h"
#include "modules/capture/sequence.h"
#include "sim/render_sequence.h"

namespace touchdown {

int ContactSheetCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"out", true}, {"count", true}});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 1) return UsageError("contact-sheet needs exactly one SEQDIR");
  if (!args.Has("out")) return UsageError("contact-sheet needs --out PNG");
  int count = 6;
  if (!args.Int("count", &count)) return UsageError(args.error());
  if (count < 1 || count > 64) return UsageError("--count must be in [1, 64]" + Got(count));
  auto seq = SequenceReader::Open(args.positional()[0]);
  if (!seq.ok()) return Fail(seq.status());
  const int n = std::min<int>(count, seq->frames().size());
  const int tile_w = 320, tile_h = tile_w * seq->camera().camera.height() / seq->camera().camera.width();
  cv::Mat sheet(n * tile_h, 2 * tile_w, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int k = 0; k < n; ++k) {
    const size_t idx = n == 1 ? 0 : static_cast<size_t>(k) * (seq->frames().size() - 1) / (n - 1);
    auto frame = seq->ReadFrame(idx);
    if (!frame.ok()) return Fail(frame.status());
    cv::Mat img8 = frame->image, tile, colour;
    if (img8.depth() == CV_16U) img8.convertTo(img8, CV_8U, 1.0 / 257);
    cv::resize(img8, tile, {tile_w, tile_h}, 0, 0, cv::INTER_AREA);
    cv::cvtColor(tile, colour, cv::COLOR_GRAY2BGR);
    colour.copyTo(sheet(cv::Rect(0, k * tile_h, tile_w, tile_h)));
    cv::putText(sheet, "frame " + std::to_string(seq->frames()[idx].index), {8, k * tile_h + 20},
                cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 255, 255}, 1);
    if (seq->has_truth()) {
      auto depth = seq->ReadTruthDepth(idx);
      if (depth.ok()) {
        double lo, hi;
        cv::Mat valid = *depth == *depth;  // not NaN
        cv::minMaxLoc(*depth, &lo, &hi, nullptr, nullptr, valid);
        cv::Mat d8, dcol, dt;
        depth->convertTo(d8, CV_8U, 255.0 / std::max(hi - lo, 1e-6), -255.0 * lo / std::max(hi - lo, 1e-6));
        cv::applyColorMap(d8, dcol, cv::COLORMAP_TURBO);
        dcol.setTo(cv::Scalar(0, 0, 0), ~valid);
        cv::resize(dcol, dt, {tile_w, tile_h}, 0, 0, cv::INTER_AREA);
        dt.copyTo(sheet(cv::Rect(tile_w, k * tile_h, tile_w, tile_h)));
        char label[96];
        std::snprintf(label, sizeof(label), "depth %.1f-%.1f m", lo, hi);
        cv::putText(sheet, label, {tile_w + 8, k * tile_h + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1);
      }
    }
  }
  if (!cv::imwrite(args.Str("out"), sheet)) return Fail(Status::Error(args.Str("out") + ": cannot write PNG"));
  std::printf("wrote %s (%d frames)\n", args.Str("out").c_str(), n);
  return 0;
}

}  // namespace touchdown
