#pragma once
// `touchdown detect`, `touchdown eval target` (issue 6) and `touchdown eval motion` (issue 5).

namespace touchdown {

int DetectCommand(int argc, char** argv);
int EvalTargetCommand(int argc, char** argv);
int EvalMotionCommand(int argc, char** argv);

}  // namespace touchdown
