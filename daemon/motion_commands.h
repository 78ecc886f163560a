#pragma once
// `touchdown eval motion` (issue 5).

namespace touchdown {

int EvalMotionCommand(int argc, char** argv);

}  // namespace touchdown
