#pragma once
// Small file-system steps every command shares, with errors that name the path.

#include <cstddef>
#include <string>

#include "modules/common/status.h"

namespace touchdown {

// Creates `dir` and its parents (nothing when it exists): "DIR: cannot create (reason)" on failure.
Status CreateDirectories(const std::string& dir);

// Writes `contents` to PATH.tmp, then renames it over `path`: a reader (or a
// crash) sees the old file or the new one, never half of one.
Status WriteFileAtomically(const std::string& path, const std::string& contents);

// The whole of a regular file, refused with "PATH: reason" when it is missing,
// a directory, unreadable or over `max_bytes`. YAML is parsed from this text
// (YAML::Load), never with YAML::LoadFile: yaml-cpp 0.7 leaks its 2 KiB read
// buffer when LoadFile is handed a directory (a config fuzz under ASan found it).
StatusOr<std::string> ReadTextFile(const std::string& path, std::size_t max_bytes = std::size_t{64} << 20);

}  // namespace touchdown
