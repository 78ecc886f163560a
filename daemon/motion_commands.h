#pragma once
// `touchdown eval motion` (issue 5) and `touchdown replay` (issue 8).

namespace touchdown {

int EvalMotionCommand(int argc, char** argv);
int ReplayCommand(int argc, char** argv);

}  // namespace touchdown
