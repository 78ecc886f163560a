#include "modules/common/files.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

namespace fs = std::filesystem;

TEST(ReadTextFile, ReadsTheWholeFileAndNamesWhatIsWrong) {
  const fs::path dir = fs::temp_directory_path() / ("td_files_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string text = std::string("a: 1\n\0b: 2\n", 11) + std::string(5000, 'x');
  ASSERT_TRUE(WriteFileAtomically((dir / "f.yaml").string(), text).ok());
  auto got = ReadTextFile((dir / "f.yaml").string());
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(*got, text);  // NULs and all

  auto missing = ReadTextFile((dir / "none.yaml").string());
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("none.yaml: no such file"), std::string::npos) << missing.status().message();
  auto directory = ReadTextFile(dir.string());
  ASSERT_FALSE(directory.ok());
  EXPECT_NE(directory.status().message().find("is a directory"), std::string::npos) << directory.status().message();
  auto big = ReadTextFile((dir / "f.yaml").string(), 100);
  ASSERT_FALSE(big.ok());
  EXPECT_NE(big.status().message().find("5011 bytes, more than the 100"), std::string::npos) << big.status().message();
  auto device = ReadTextFile("/dev/null");
  ASSERT_FALSE(device.ok());
  EXPECT_NE(device.status().message().find("not a regular file"), std::string::npos) << device.status().message();
  { std::ofstream(dir / "empty.yaml"); }
  auto empty = ReadTextFile((dir / "empty.yaml").string());
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->empty());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace touchdown
