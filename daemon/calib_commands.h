#pragma once
// `touchdown calib ...` and `touchdown render-calib` (issue 9).

namespace touchdown {
int CalibCommand(int argc, char** argv);
int RenderCalibCommand(int argc, char** argv);
}  // namespace touchdown
