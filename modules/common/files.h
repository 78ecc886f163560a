#pragma once
// Small file-system steps every command shares, with errors that name the path.

#include <string>

#include "modules/common/status.h"

namespace touchdown {

// Creates `dir` and its parents (nothing when it exists): "DIR: cannot create (reason)" on failure.
Status CreateDirectories(const std::string& dir);

// Writes `contents` to PATH.tmp, then renames it over `path`: a reader (or a
// crash) sees the old file or the new one, never half of one.
Status WriteFileAtomically(const std::string& path, const std::string& contents);

}  // namespace touchdown
