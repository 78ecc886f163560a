#include "modules/common/files.h"

#include <filesystem>
#include <system_error>

namespace touchdown {

Status CreateDirectories(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error(dir + ": cannot create (" + ec.message() + ")");
  return Status::Ok();
}

}  // namespace touchdown
