#include "daemon/commands/cli_args.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <set>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>
#include <glog/logging.h>

namespace touchdown {

extern const char kUsage[];
const char kUsage[] =
    "usage: touchdown <command> [options]\n"
    "\n"
    "commands:\n"
    "  render --world WORLD.yaml --out DIR [--frames N] [--seed S] [--dem PATH] [--ortho PATH]\n"
    "         [--lat DEG --lon DEG] [--altitude-agl M] [--speed MPS] [--width W --height H]\n"
    "         [--size-m M] [--no-depth] [--threads T] [--overwrite] [--gpsins-model world|realistic]\n"
    "         [--camera-time-offset-s S] [--imu]\n"
    "      Renders a sequence directory (frames, GPS/INS, truth poses/depth/DEM/safe mask).\n"
    "  contact-sheet SEQDIR --out PNG [--count N]\n"
    "      Tiles N frames of a sequence beside their truth depth.\n"
    "  eval depth SEQDIR [--out DIR] [--frames-per-reference N] [--reference-stride S]\n"
    "         [--poses truth|FILE.tum] [--sgbm-baseline-m B] [--max-references R] [--threads T] [--no-peers]\n"
    "      RMFPP depth against OpenCV StereoSGBM (fixed and dynamic baseline); writes DIR/report.json.\n"
    "  eval landing SEQDIR [--out DIR] [--poses truth|FILE.tum] [--points depth|truth]\n"
    "         [--frames-per-reference N] [--reference-stride S] [--slope-margin-sigmas K] [--obstacle-margin-sigmas K] [--error-correlation-m L]\n"
    "      Depth (or noisy truth points) into the map; candidates against truth/safe_mask.tif.\n"
    "  eval motion SEQDIR [--method gpsins|iekf|analytic|window|offline|all] [--out DIR] [--window-frames N] [--iterations I]\n"
    "         [--max-landmarks L] [--anchor-sigma-m S] [--anchor-sigma-rad S] [--sparse] [--no-chain] [--analytic-refine] [--rho R]\n"
    "         [--accel-sigma A] [--angular-accel-sigma W] [--max-frames N] [--estimate-time-offset]\n"
    "         [--gps-bias-sigma-m S] [--gps-velocity-sigma-mps S] [--gps-velocity-bias-sigma-mps S] [--gps-attitude-walk-rad-per-sqrt-s W] [--gps-attitude-bias-sigma-rad S] [--no-imu] [--gps-position-sigma-m S] [--gps-attitude-sigma-rad S] [--iekf-... see README]\n"
    "      Motion stamps by each method against truth; writes DIR/poses_<method>.tum and DIR/report.json.\n"
    "  eval target [--synthetic N] [--seed S] [--out DIR] [--world-views V] [--tau T] [--no-peer] [--save-images]\n"
    "      Landing-target detector ROC on rendered terrain with pasted targets, against OpenCV\n"
    "      findChessboardCornersSB; writes DIR/report.json and DIR/roc.png.\n"
    "  eval campaign [--worlds N] [--seed S] [--first I] [--out DIR] [--poses truth|window] [--frames F]\n"
    "         [--dem PATH[@LAT,LON]]... [--max-redraws R] [--keep-sequences]\n"
    "      The map judged over N drawn worlds (terrain, altitude, image formation, renderer): pooled\n"
    "      false-safe, recall, depth sigma calibration; writes DIR/campaign.json, worlds.csv, plots.\n"
    "  eval altitude-sweep --world WORLD.yaml [--altitudes 50,100,200,300,500] [--poses truth|window] [--out DIR]\n"
    "         [--dem PATH] [--speed MPS] [--fps F] [--span-fraction F | --span-s S] [--references R] [--min-track-m M]\n"
    "         [--max-frames-per-reference N] [--sgbm-baseline-m B] [--terrain-resolution-m M] [--keep-sequences]\n"
    "      Depth and map error against altitude over one world (RMFPP beside StereoSGBM): log-log slopes,\n"
    "      what the map certifies from each height; writes DIR/altitude_sweep.{json,csv,md}, error_vs_range.png.\n"
    "  eval calib [--sessions N] [--seed S] [--out DIR] [--views V] [--attitude-sigma-deg A] [--position-sigma-m P]\n"
    "         [--keep-images]\n"
    "      Camera-to-GPS/INS calibration over N rendered translating sessions (pnp with the lever arm, beside\n"
    "      the homography method): errors against the truth, sigma coverage; writes DIR/eval_calib.{json,csv,md}.\n"
    "  detect IMAGE... [--square-px MIN:MAX] [--tau T] [--board NxM] [--json]\n"
    "      Landing-target detection, one line (or JSON object) per image.\n"
    "  replay SEQDIR --out DIR [--poses truth|gpsins|iekf|analytic|window] [--config FILE]\n"
    "      The sequence through the whole threaded pipeline as fast as it runs: DIR/map.tif, map.png,\n"
    "      map.tdmap, candidates.json, poses.tum, report.json (per-stage ms and drops; truth metrics).\n"
    "  export MAP.tdmap --geotiff OUT.tif [--png OUT.png] [--ply OUT.ply] [--resolution M | --level N] [--crs EPSG:N|utm]\n"
    "      Map snapshot to a multi-band GeoTIFF (elevation, variance, appearance, score, candidates,\n"
    "      source level; overviews from the map's coarser levels), each pixel from the finest level that knows it.\n"
    "  calib intrinsics --images DIR --board CxR --square-m S --out camera.yaml\n"
    "  calib gpsins-gpsins A.csv B.csv [--max-dt-s D] --out R.yaml\n"
    "  calib camera-gpsins --images DIR --gpsins G.csv --camera camera.yaml --board CxR --square-m S\n"
    "         [--method pnp|homography] [--attitude-sigma-deg S] [--max-dt-s D]\n"
    "         [--lever-arm [--board-origin N,E,D] [--position-sigma-m P]] --out cam_from_body.yaml\n"
    "  calib compose VEHICLE_FROM_PLATFORM.yaml PLATFORM_FROM_CAM.yaml --out VEHICLE_FROM_CAM.yaml\n"
    "      Camera intrinsics (OpenCV chessboard), GPS/INS-to-GPS/INS and camera-to-GPS/INS rotations (seed 6.4).\n"
    "  render-calib --out DIR [--seed S] [--views N] [--noise SIGMA] [--translating]\n"
    "      Writes a synthetic calibration session with known truth (DIR/truth.yaml).\n"
    "  planner (--serial DEVICE [--baud B] | --mavlink URL) [--config FILE]\n"
    "         [--candidate EAST_M,NORTH_M,GROUND_HEIGHT_M] [--ground-height M] [--auto-approve S]\n"
    "      Planner and vehicle link alone: enables at the first valid STATE, box search; with --candidate\n"
    "      spirals there after the first square, holds for approval, lands on OPERATOR approve (or S s into\n"
    "      the hold with --auto-approve, the monitor's path). --mavlink\n"
    "      URL (udpin://HOST:PORT, udpout://HOST:PORT, serial:///dev/DEV:BAUD) talks MAVLink 2 to PX4/ArduPilot.\n"
    "  flightsim (--serial DEVICE [--baud B] | --mavlink URL) [--protocol touchdown|mavlink]\n"
    "         [--autopilot px4|ardupilot] [--lat DEG --lon DEG --height M] [--ground-height M] [--yaw-deg D]\n"
    "         [--seed S] [--position-sigma M] [--auto-approve S] [--exit-on-landed]\n"
    "      Flight-computer simulator speaking the link protocol on DEVICE, or MAVLink 2 as a PX4 (ArduPilot)\n"
    "      in offboard (guided) mode would.\n"
    "  pty-bridge PATH_A PATH_B\n"
    "      Two linked pseudo-terminals (a software null-modem cable) until Ctrl-C.\n"
    "\n"
    "every command: -v N  more log detail on stderr (1: a line per frame)\n";

namespace {
const char* g_program = "touchdown";
const char* g_usage = kUsage;
}  // namespace

void SetProgram(const char* name, const char* usage) {
  g_program = name;
  g_usage = usage;
}

std::string UsageFor(const std::string& command) {
  std::string out;
  bool in = false;
  size_t start = 0;
  const std::string text = g_usage;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(start, end - start);
    start = end + 1;
    // An entry: two spaces, then the command; its description is indented further.
    const bool entry = line.size() > 2 && line.compare(0, 2, "  ") == 0 && line[2] != ' ';
    if (entry) {
      const std::string rest = line.substr(2);
      in = rest.compare(0, command.size(), command) == 0 && (rest.size() == command.size() || rest[command.size()] == ' ');
    } else if (line.empty() || line[0] != ' ') {
      in = false;
    }
    if (in) out += line + "\n";
  }
  return out;
}

bool WantsHelp(int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i)
    if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) return true;
  return false;
}

// The parsing is CLI11's (Debian libcli11-dev, header-only, this file only):
// each whitelisted key becomes an option (--key VALUE, --key=VALUE; the last
// of several wins) or a flag, everything else that is not an option is
// positional (a value starting with '-' and a digit is a value, e.g.
// --candidate -12,5,3). CLI11's own --help is off: WantsHelp answers it with
// the usage text before any command parses. Its errors are said in this
// tool's words ("unknown option --x", "--x needs a value", "--x takes no
// value"), which UsageError prefixes with the tool's name.
Args::Args(int argc, char** argv, int first, const std::map<std::string, bool>& spec) {
  std::vector<std::string> args;
  std::set<std::string> empty;  // --key= : an empty value, which the command judges (CLI11 would call it missing)
  for (int i = std::min(first, argc); i < argc; ++i) {
    const std::string a = argv[i];
    const size_t eq = a.rfind("--", 0) == 0 ? a.find('=') : std::string::npos;
    const auto it = eq == std::string::npos ? spec.end() : spec.find(a.substr(2, eq - 2));
    if (it != spec.end() && !it->second) {
      // A flag given a value: CLI11 would read --flag=false as false; refused, as a value it ignores would be.
      error_ = "--" + it->first + " takes no value";
      return;
    }
    if (it != spec.end() && eq + 1 == a.size()) {
      empty.insert(it->first);
      continue;
    }
    args.push_back(a);
  }
  CLI::App app;
  app.set_help_flag();  // answered before parsing (WantsHelp)
  app.allow_extras(true);  // unknown options are named below, in order
  std::map<std::string, std::string> text;
  std::map<std::string, CLI::Option*> options;
  for (const auto& [key, takes_value] : spec) {
    options[key] = takes_value ? app.add_option("--" + key, text[key])->multi_option_policy(CLI::MultiOptionPolicy::TakeLast)
                               : app.add_flag("--" + key);
  }
  app.add_option("positional", positional_);
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first
  try {
    app.parse(args);
  } catch (const CLI::ArgumentMismatch& e) {
    // A value-taking option at the end. CLI11 says "--key: 1 required TEXT
    // missing"; the colon keeps --frames from matching --frames-per-reference.
    for (const auto& [key, o] : options)
      if (spec.at(key) && std::string(e.what()).find("--" + key + ":") != std::string::npos) {
        error_ = "--" + key + " needs a value";
        return;
      }
    error_ = e.what();
    return;
  } catch (const CLI::ParseError& e) {
    error_ = e.what();
    return;
  }
  for (const std::string& extra : app.remaining()) {
    if (extra.empty() || extra[0] != '-' || extra == "-") continue;
    error_ = "unknown option " + extra.substr(0, extra.find('='));
    return;
  }
  for (const auto& [key, o] : options)
    if (o->count() > 0) values_[key] = spec.at(key) ? text[key] : std::string(1, '1');
  for (const std::string& key : empty) values_.try_emplace(key);
}

bool ParseTriple(const std::string& s, double v[3]) {
  std::istringstream in(s);
  char c1 = 0, c2 = 0;
  if (!(in >> v[0] >> c1 >> v[1] >> c2 >> v[2]) || c1 != ',' || c2 != ',') return false;
  in >> std::ws;
  return in.eof() && std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

bool Args::Num(const std::string& k, double* out) {
    if (!Has(k)) return true;
    char* end = nullptr;
    const double v = std::strtod(values_[k].c_str(), &end);
    if (end == values_[k].c_str() || *end != '\0' || !std::isfinite(v)) {
      error_ = "--" + k + " must be a number, got '" + values_[k] + "'";
      return false;
    }
    *out = v;
    return true;
}

bool Args::Int(const std::string& k, int* out) {
    double v = *out;
    if (!Num(k, &v)) return false;
    if (v != std::floor(v) || std::abs(v) > 2e9) {
      error_ = "--" + k + " must be an integer, got '" + values_[k] + "'";
      return false;
    }
    *out = static_cast<int>(v);
    return true;
}

int UsageError(const std::string& msg) {
  std::cerr << g_program << ": " << msg << "\n\n" << g_usage;
  return 2;
}

int Fail(const Status& s) {
  std::cerr << g_program << ": " << s.message() << "\n";
  return 1;
}

// A progress bar on a terminal, a line every 10 % otherwise.
void InitLogging(int* argc, char** argv) {
  FLAGS_logtostderr = true;
  int out = 1;
  for (int i = 1; i < *argc; ++i) {
    const std::string a = argv[i];
    if ((a == "-v" || a == "--v") && i + 1 < *argc) {
      FLAGS_v = std::atoi(argv[++i]);
      continue;
    }
    if (a.rfind("-v=", 0) == 0 || a.rfind("--v=", 0) == 0) {
      FLAGS_v = std::atoi(a.c_str() + a.find('=') + 1);
      continue;
    }
    argv[out++] = argv[i];
  }
  *argc = out;
  argv[out] = nullptr;
  google::InitGoogleLogging(argv[0]);
}

void LogLine(const Clock& clock, const std::string& who, const std::string& line) {
  char t[32];
  std::snprintf(t, sizeof t, "%9.2f", clock.Now().seconds());
  std::cerr << "[" << t << " s] " << who << ": " << line << "\n";
}

std::function<void(int, int)> ProgressBar(const std::string& label) {
  const bool tty = isatty(STDERR_FILENO);
  return [label, tty, last = -1](int done, int total) mutable {
    const int pct = total > 0 ? 100 * done / total : 100;
    if (tty) {
      const int width = 30, fill = width * done / std::max(total, 1);
      std::fprintf(stderr, "\r%s [%s%s] %d/%d", label.c_str(), std::string(fill, '#').c_str(),
                   std::string(width - fill, '.').c_str(), done, total);
      if (done == total) std::fprintf(stderr, "\n");
    } else if (pct / 10 != last / 10 || done == total) {
      std::fprintf(stderr, "%s %d/%d (%d%%)\n", label.c_str(), done, total, pct);
    }
    last = pct;
  };
}


}  // namespace touchdown
