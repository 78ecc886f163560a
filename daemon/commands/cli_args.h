#pragma once
// Command-line helpers shared by the `touchdown` subcommands.

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "modules/common/clock.h"
#include "modules/common/status.h"

namespace touchdown {

extern const char kUsage[];

// Both mains call this first: glog to stderr (severity, time and source on
// every line), `-v N` (anywhere on the command line, removed from argv)
// turns on VLOG(N) detail, e.g. -v 1 for one line per frame.
void InitLogging(int* argc, char** argv);

// The tool that UsageError and Fail speak for: its name (the errors' prefix)
// and its usage text. Default: touchdown and kUsage.
void SetProgram(const char* name, const char* usage);
// The entries of the usage text for `command` ("render", "eval", "eval depth",
// "calib intrinsics"): each entry whose line starts with it, with the
// indented lines under it; empty when there is none.
std::string UsageFor(const std::string& command);
// argv[first..] holds --help or -h.
bool WantsHelp(int argc, char** argv, int first);

// "--key value" / "--key=value" / "--flag" with a whitelist (true = takes a
// value), parsed by CLI11; the rest is positional. error() names the problem.
class Args {
 public:
  Args(int argc, char** argv, int first, const std::map<std::string, bool>& spec);
  const std::string& error() const { return error_; }
  bool Has(const std::string& k) const { return values_.count(k) > 0; }
  std::string Str(const std::string& k) const { return Has(k) ? values_.at(k) : ""; }
  // Parse a number / integer into *out when present; false (and error()) on bad text.
  bool Num(const std::string& k, double* out);
  bool Int(const std::string& k, int* out);
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
  std::string error_;
};

// "A,B,C": three finite numbers separated by commas, nothing else (--candidate, --board-origin).
bool ParseTriple(const std::string& s, double v[3]);

// Prints the message and usage; returns 2.
int UsageError(const std::string& msg);
// Prints the status message; returns 1.
int Fail(const Status& s);
// "[   12.34 s] who: line" on stderr, the time from `clock` (planner, flightsim).
void LogLine(const Clock& clock, const std::string& who, const std::string& line);
// A progress bar on a terminal, a line every 10 % otherwise.
std::function<void(int, int)> ProgressBar(const std::string& label);

}  // namespace touchdown
