#include "modules/common/files.h"

#include <filesystem>
#include <fstream>
#include <system_error>

namespace touchdown {

Status CreateDirectories(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error(dir + ": cannot create (" + ec.message() + ")");
  return Status::Ok();
}

Status WriteFileAtomically(const std::string& path, const std::string& contents) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << contents;
    out.flush();
    if (!out) return Status::Error(path + ": cannot write");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::Error(path + ": cannot write (" + ec.message() + ")");
  return Status::Ok();
}

StatusOr<std::string> ReadTextFile(const std::string& path, std::size_t max_bytes) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return Status::Error(path + ": no such file");
  if (fs::is_directory(st)) return Status::Error(path + ": is a directory, not a file");
  if (!fs::is_regular_file(st)) return Status::Error(path + ": not a regular file");
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec) return Status::Error(path + ": cannot be read (" + ec.message() + ")");
  if (size > max_bytes)
    return Status::Error(path + ": " + std::to_string(size) + " bytes, more than the " + std::to_string(max_bytes) +
                         " this reader takes");
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error(path + ": cannot be opened");
  std::string text(static_cast<std::size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  if (in.gcount() != static_cast<std::streamsize>(size)) return Status::Error(path + ": cannot be read");
  return text;
}

}  // namespace touchdown
