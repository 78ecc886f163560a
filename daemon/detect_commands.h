#pragma once
// `touchdown detect` and `touchdown eval target` (issue 6).

namespace touchdown {

int DetectCommand(int argc, char** argv);
int EvalTargetCommand(int argc, char** argv);

}  // namespace touchdown
