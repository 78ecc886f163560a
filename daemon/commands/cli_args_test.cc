#include "daemon/commands/cli_args.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

// Args over a command line given as words (argv[0] and the command are skipped, as the commands do).
struct Line {
  explicit Line(std::vector<std::string> w) : words(std::move(w)) {
    for (std::string& s : words) argv.push_back(s.data());
    argv.push_back(nullptr);
  }
  Args Parse(const std::map<std::string, bool>& spec) { return Args(static_cast<int>(words.size()), argv.data(), 2, spec); }
  std::vector<std::string> words;
  std::vector<char*> argv;
};

const std::map<std::string, bool> kSpec = {{"out", true}, {"frames", true}, {"candidate", true}, {"overwrite", false}};

TEST(Args, ValuesFlagsAndPositionalsInAnyOrder) {
  Line l({"touchdown", "render", "SEQ", "--out=DIR", "--overwrite", "--frames", "40", "MORE"});
  Args a = l.Parse(kSpec);
  ASSERT_EQ(a.error(), "");
  EXPECT_EQ(a.Str("out"), "DIR");
  EXPECT_TRUE(a.Has("overwrite"));
  int frames = 0;
  EXPECT_TRUE(a.Int("frames", &frames));
  EXPECT_EQ(frames, 40);
  EXPECT_EQ(a.positional(), (std::vector<std::string>{"SEQ", "MORE"}));
  EXPECT_FALSE(a.Has("candidate"));
}

TEST(Args, NegativeNumbersAreValuesAndTheLastOfSeveralWins) {
  Line l({"touchdown", "planner", "--candidate", "-12,5,3", "--frames", "-3", "--frames", "7"});
  Args a = l.Parse(kSpec);
  ASSERT_EQ(a.error(), "");
  EXPECT_EQ(a.Str("candidate"), "-12,5,3");
  EXPECT_EQ(a.Str("frames"), "7");
}

TEST(Args, BadLinesAreNamed) {
  EXPECT_EQ(Line({"t", "c", "--bogus", "1"}).Parse(kSpec).error(), "unknown option --bogus");
  EXPECT_EQ(Line({"t", "c", "--bogus=1"}).Parse(kSpec).error(), "unknown option --bogus");
  EXPECT_EQ(Line({"t", "c", "--out"}).Parse(kSpec).error(), "--out needs a value");
  // Keys that share a prefix are told apart.
  const std::map<std::string, bool> prefixed = {{"frames", true}, {"frames-per-reference", true}};
  EXPECT_EQ(Line({"t", "c", "--frames", "3", "--frames-per-reference"}).Parse(prefixed).error(), "--frames-per-reference needs a value");
  EXPECT_EQ(Line({"t", "c", "--frames-per-reference", "3", "--frames"}).Parse(prefixed).error(), "--frames needs a value");
  // The word after an option that takes a value is its value, whatever it looks like (as getopt does).
  EXPECT_EQ(Line({"t", "c", "--out", "--overwrite"}).Parse(kSpec).Str("out"), "--overwrite");
  EXPECT_EQ(Line({"t", "c", "--overwrite=0"}).Parse(kSpec).error(), "--overwrite takes no value");
  Args bad = Line({"t", "c", "--frames", "4x"}).Parse(kSpec);
  int frames = 0;
  EXPECT_FALSE(bad.Int("frames", &frames));
  EXPECT_EQ(bad.error(), "--frames must be a number, got '4x'");
  // An empty value is the command's to judge (export: "--crs needs a CRS").
  Args empty = Line({"t", "c", "--out="}).Parse(kSpec);
  EXPECT_EQ(empty.error(), "");
  EXPECT_TRUE(empty.Has("out"));
  EXPECT_EQ(empty.Str("out"), "");
}

}  // namespace
}  // namespace touchdown
