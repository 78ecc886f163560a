#pragma once
// Small file-system steps every command shares, with errors that name the path.

#include <string>

#include "modules/common/status.h"

namespace touchdown {

// Creates `dir` and its parents (nothing when it exists): "DIR: cannot create (reason)" on failure.
Status CreateDirectories(const std::string& dir);

}  // namespace touchdown
