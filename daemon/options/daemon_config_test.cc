#include "daemon/options/daemon_config.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "daemon/options/pipeline_config.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

std::string WriteConfig(const std::string& text) {
  static int n = 0;
  const fs::path p = fs::temp_directory_path() / ("td_dcfg_" + std::to_string(::getpid()) + "_" + std::to_string(n++) + ".yaml");
  std::ofstream(p) << text;
  return p.string();
}

TEST(DaemonConfig, ShippedReplayFileHoldsTheDefaultsAndValidates) {
  auto c = LoadDaemonConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/replay.yaml");
  ASSERT_TRUE(c.ok()) << c.status().message();
  const PipelineOptions d;
  EXPECT_EQ(c->mode, "replay");
  EXPECT_EQ(c->pipeline.poses, d.poses);
  EXPECT_EQ(c->pipeline.detect_every, d.detect_every);
  EXPECT_EQ(c->pipeline.frame_queue, d.frame_queue);
  EXPECT_EQ(c->pipeline.stage_queue, d.stage_queue);
  EXPECT_EQ(c->pipeline.depth.max_frames_per_reference, d.depth.max_frames_per_reference);
  EXPECT_EQ(c->pipeline.depth.reference_stride, d.depth.reference_stride);
  EXPECT_EQ(c->pipeline.depth.filter.max_rel_sigma, d.depth.filter.max_rel_sigma);
  EXPECT_EQ(c->pipeline.depth.parallax.initial_search_px, d.depth.parallax.initial_search_px);
  EXPECT_EQ(c->snapshot_interval_s, DaemonConfig().snapshot_interval_s);
  EXPECT_TRUE(c->Validate().ok()) << c->Validate().message();
}

// One key table drives reading and the printed effective config: what
// --check-config prints loads back to the same config, for every shipped file.
TEST(DaemonConfig, TheEffectiveConfigRoundTripsThroughItsOwnTable) {
  for (const char* name : {"replay.yaml", "sim.yaml", "sim-mavlink.yaml", "flight.yaml", "chaos.yaml", "soak.yaml"}) {
    auto c = LoadDaemonConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/" + name);
    ASSERT_TRUE(c.ok()) << name << ": " << c.status().message();
    c->monitor.token.clear();  // printed masked
    const std::string yaml = EffectiveConfigYaml(*c);
    EXPECT_NE(yaml.find("pipeline:"), std::string::npos) << yaml;
    EXPECT_NE(yaml.find("max_slope_deg:"), std::string::npos) << yaml;
    auto again = LoadDaemonConfig(WriteConfig(yaml));
    ASSERT_TRUE(again.ok()) << name << ": " << again.status().message() << "\n" << yaml;
    EXPECT_EQ(EffectiveConfigYaml(*again), yaml) << name;
  }
}

// sim.faults (make chaos): a list of maps, each named by its place when wrong.
TEST(DaemonConfig, TheFaultScheduleIsReadAndItsErrorsNamed) {
  auto c = LoadDaemonConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/chaos.yaml");
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->sim.faults.size(), 8u);
  EXPECT_EQ(c->sim.faults[3].kind, SimFault::Kind::kGpsJump);
  EXPECT_DOUBLE_EQ(c->sim.faults[3].offset_m, 50);
  EXPECT_EQ(c->sim.faults[5].count, 3000);
  EXPECT_TRUE(c->sim.resume);
  EXPECT_TRUE(c->Validate().ok()) << c->Validate().message();
  const std::string head = "mode: sim\ncamera: sim\nsim:\n  world: " + std::string(TOUCHDOWN_SOURCE_DIR) + "/config/worlds/procedural.yaml\n";
  struct Case {
    const char* faults;
    const char* names;
  } cases[] = {
      {"  faults: {kind: state_loss}\n", "sim.faults must be a list"},
      {"  faults: [state_loss]\n", "sim.faults[0] must be a map"},
      {"  faults: [{kind: cosmic_ray, at_s: 3}]\n", "sim.faults[0].kind: must be camera_stall|"},
      {"  faults: [{kind: state_loss, at_s: 3, duration_s: 2, when: now}]\n", "sim.faults[0].when"},
      {"  faults: [{kind: state_loss, at_s: 3, duration_s: lots}]\n", "sim.faults[0].duration_s"},
      {"  faults: [{kind: state_loss, at_s: 3}]\n", "sim.faults[0] (state_loss): duration_s"},
      {"  faults: [{kind: corrupt_frames, at_s: 3, count: 3}, {kind: camera_stall, at_s: 5, duration_s: 1}]\n", "sim.faults[1] (camera_stall): at_s"},
  };
  for (const Case& k : cases) {
    auto bad = LoadDaemonConfig(WriteConfig(head + k.faults));
    const std::string msg = bad.ok() ? bad->Validate().message() : bad.status().message();
    EXPECT_NE(msg.find(k.names), std::string::npos) << k.faults << " -> " << msg;
  }
}

// Found by td_config_fuzzer: YAML's explicit-key form with a key that is not a
// scalar ("? dir: x" makes the map {dir: x} a key) threw out of LoadDaemonConfig
// as a yaml-cpp bad conversion, unnamed.
TEST(DaemonConfig, AKeyThatIsNotANameIsNamedNotThrown) {
  for (const char* text : {"mode: replay\ncamera: replay:/x\nstate:\n ? dir: x\n", "? [a, b]\n: 1\nmode: replay\n",
                           "mode: replay\npipeline: {? {depth: 1}: 2}\n"}) {
    StatusOr<DaemonConfig> c = Status::Error("not loaded");
    EXPECT_NO_THROW(c = LoadDaemonConfig(WriteConfig(text))) << text;
    ASSERT_FALSE(c.ok()) << text;
    EXPECT_NE(c.status().message().find("has a key that is not a name"), std::string::npos) << c.status().message();
  }
}

TEST(DaemonConfig, ABadValueIsNamedWithItsKeyAndWhatWasGiven) {
  auto c = LoadDaemonConfig(WriteConfig("pipeline:\n  frame_queue: lots\n  landing: {max_slope_deg: [1, 2]}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("pipeline.frame_queue must be an integer (decimal digits, no leading zeros), got 'lots'"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("pipeline.landing.max_slope_deg must be a finite number, got a list"), std::string::npos)
      << c.status().message();
}

TEST(DaemonConfig, BadKeysAndValuesAreNamed) {
  auto c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\nstate: {dir: s, interval: 3}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("state.interval"), std::string::npos) << c.status().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {depth: {frames_per_reference: many}}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("pipeline.depth.frames_per_reference"), std::string::npos) << c.status().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {depth: {initial_search_px: 100}}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("depth.initial_search_px"), std::string::npos) << c->Validate().message();
  c = LoadDaemonConfig(WriteConfig("mode: orbit\ncamera: replay:/x\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("mode must be replay|sim|flight, got 'orbit'"), std::string::npos);
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: sim\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("mode replay needs camera replay:SEQDIR"), std::string::npos);
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: 'replay:'\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("needs its argument"), std::string::npos);
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {frame_queue: 0}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("frame_queue"), std::string::npos);
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\nstate: {snapshot_interval_s: -1}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("snapshot_interval_s"), std::string::npos);
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {window: {gps_velocity_sigma_mps: -1}}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("gps_velocity_sigma_mps"), std::string::npos) << c->Validate().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {window: {gps_attitude_walk_rad_per_sqrt_s: 1}}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("window.gps_attitude_walk_rad_per_sqrt_s must be in [0, 0.1]"), std::string::npos)
      << c->Validate().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {window: {gps_attitude_bias_sigma_rad: 0}}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("window.gps_attitude_bias_sigma_rad must be in (0, 0.5]"), std::string::npos)
      << c->Validate().message();
  // Issue 25's config quirks: a second `mode:` was accepted, 010 read as
  // octal 8, frames_per_reference 2000000000 accepted.
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\nmode: flight\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("duplicate key 'mode'"), std::string::npos) << c.status().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {depth: {reference_stride: 3}, depth: {}}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("duplicate key 'pipeline.depth'"), std::string::npos) << c.status().message();
  for (const char* v : {"010", "0x10", "1e3", "12.0", "+"}) {
    c = LoadDaemonConfig(WriteConfig(std::string("mode: replay\ncamera: replay:/x\npipeline: {frame_queue: ") + v + "}\n"));
    ASSERT_FALSE(c.ok()) << v;
    EXPECT_NE(c.status().message().find("pipeline.frame_queue must be an integer (decimal"), std::string::npos) << c.status().message();
  }
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/x\npipeline: {depth: {frames_per_reference: 2000000000}}\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_NE(c->Validate().message().find("depth.max_frames_per_reference must be in [2, 1000]"), std::string::npos)
      << c->Validate().message();
  // --check-config opens what the config names (issue 25: a missing DEM or sequence said OK).
  const std::string world = WriteConfig("origin: {lat_deg: 0.3, lon_deg: 6.7, height_m: 0}\nterrain: {dem: /nonexistent/x.dt1}\n");
  c = LoadDaemonConfig(WriteConfig("mode: sim\ncamera: sim\nsim: {world: " + world + "}\n"));
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_NE(c->Validate().message().find("terrain.dem: /nonexistent/x.dt1"), std::string::npos) << c->Validate().message();
  c = LoadDaemonConfig(WriteConfig("mode: replay\ncamera: replay:/nonexistent/seq\n"));
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->Validate().ok());
  EXPECT_NE(CheckConfigFiles(*c).message().find("/nonexistent/seq: not a directory"), std::string::npos);
  c = LoadDaemonConfig("/nonexistent/touchdownd.yaml");
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("/nonexistent/touchdownd.yaml"), std::string::npos);
}

TEST(DaemonConfig, ShippedFlightFileIsTheFakeCameraAndValidates) {
  const std::string path = std::string(TOUCHDOWN_SOURCE_DIR) + "/config/flight.yaml";
  auto c = LoadDaemonConfig(path);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->mode, "flight");
  const FlightOptions f = c->FlightRunOptions();
  EXPECT_EQ(f.camera.backend, "aravis");
  EXPECT_EQ(f.camera.device, "127.0.0.1");
  EXPECT_EQ(f.intrinsics_yaml, std::string(TOUCHDOWN_SOURCE_DIR) + "/config/fake-camera.yaml") << "relative to the config";
  EXPECT_EQ(f.camera.pixel_format, "Mono8");
  EXPECT_EQ(f.pipeline.poses, "window");
  EXPECT_EQ(f.planner.serial.device, "/dev/ttyS0");
  if (capture::CameraBackendBuilt("aravis")) {
    EXPECT_TRUE(c->Validate().ok()) << c->Validate().message();
  } else {
    EXPECT_NE(c->Validate().message().find("camera backend aravis"), std::string::npos) << c->Validate().message();
  }
}

TEST(DaemonConfig, BadFlightKeysAreNamed) {
  const std::string intr = std::string(TOUCHDOWN_SOURCE_DIR) + "/config/fake-camera.yaml";
  auto c = LoadDaemonConfig(WriteConfig("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: " + intr + ", fps: 3}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("capture.fps"), std::string::npos) << c.status().message();
  c = LoadDaemonConfig(WriteConfig("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: " + intr +
                                   ", origin: {lat_deg: 0.3, lon: 6}}\n"));
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("capture.origin.lon"), std::string::npos) << c.status().message();
  auto invalid = [&](const std::string& text, const std::string& what) {
    auto d = LoadDaemonConfig(WriteConfig(text));
    ASSERT_TRUE(d.ok()) << d.status().message();
    const Status s = d->Validate();
    EXPECT_FALSE(s.ok()) << text;
    EXPECT_NE(s.message().find(what), std::string::npos) << s.message();
  };
  invalid("mode: flight\ncamera: aravis:x\nlink: {device: /dev/ttyS0}\n", "capture.intrinsics");
  invalid("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: /nonexistent/cam.yaml}\nlink: {device: /dev/ttyS0}\n",
          "/nonexistent/cam.yaml");
  // A directory as the intrinsics file (the ASan config fuzz found yaml-cpp's LoadFile leaking on it).
  invalid("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: /}\nlink: {device: /dev/ttyS0}\n", "/: is a directory");
  invalid("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: " + intr + ", pixel_format: RGB8}\nlink: {device: /dev/ttyS0}\n",
          "camera.pixel_format");
  invalid("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: " + intr + ", origin: {lat_deg: 95, lon_deg: 6, height_m: 0}}\n"
          "link: {device: /dev/ttyS0}\n", "capture.origin");
  invalid("mode: flight\ncamera: sim\ncapture: {intrinsics: " + intr + "}\n", "mode flight needs camera aravis:ID or dc1394:GUID");
  invalid("mode: flight\ncamera: aravis:x\ncapture: {intrinsics: " + intr + "}\npipeline: {poses: truth}\nlink: {device: /dev/ttyS0}\n",
          "no truth poses");
}

}  // namespace
}  // namespace touchdown

namespace touchdown {
namespace {

// A short, deterministic fuzz of the config readers (issue 25; it runs under
// ASan+UBSan in make test-sanitize): the shipped files and their effective
// configs, mutated a few thousand ways (a value swapped for a hostile one, a
// line deleted, duplicated, re-indented or cut, bytes inserted). Each either
// loads or fails with a message, and never throws; what loads and validates
// prints an effective config that loads back to itself. Its first run found
// `world: "\0"` (the config's own folder) escaping Validate as an exception.
TEST(ConfigFuzz, MutatedConfigsLoadOrFailWithAMessageAndNeverCrash) {
  const std::vector<std::string> hostile = {"",      "-1",    "0",      "1e308", "-1e308", "nan",  ".inf", "-.inf",
                                            "1e-320", "99999999999999999999", "0x10", "true", "[1, 2]", "{a: 1}",
                                            "~",     "'text'", "007",    "3.5",   "-0",    "1e3",  "\"\\0\"", "&a",
                                            "*a",    "!!binary AAAA", "|", ">-", "2147483648", "-2147483649"};
  std::vector<std::string> seeds;
  for (const char* name : {"replay.yaml", "sim.yaml", "flight.yaml", "chaos.yaml"}) {
    std::ifstream in(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/" + name);
    seeds.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    auto c = LoadDaemonConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/" + name);
    ASSERT_TRUE(c.ok()) << c.status().message();
    c->monitor.token.clear();
    seeds.push_back(EffectiveConfigYaml(*c));
  }
  const fs::path path = fs::temp_directory_path() / ("td_cfgfuzz_" + std::to_string(::getpid()) + ".yaml");
  // TD_CONFIG_FUZZ_SEED / TD_CONFIG_FUZZ_ITERS reproduce other runs (e.g. a leak a sanitizer found).
  const char* seed_env = std::getenv("TD_CONFIG_FUZZ_SEED");
  const char* iters_env = std::getenv("TD_CONFIG_FUZZ_ITERS");
  std::mt19937 rng(seed_env ? static_cast<unsigned>(std::strtoul(seed_env, nullptr, 10)) : 25u);
  const int iters = iters_env ? std::atoi(iters_env) : 3000;
  int loaded = 0, validated = 0, refused = 0;
  for (int iter = 0; iter < iters; ++iter) {
    std::string text = seeds[rng() % seeds.size()];
    const int mutations = 1 + static_cast<int>(rng() % 3);
    for (int m = 0; m < mutations && !text.empty(); ++m) {
      std::vector<size_t> starts = {0};
      for (size_t i = 0; i + 1 < text.size(); ++i)
        if (text[i] == '\n') starts.push_back(i + 1);
      const size_t line = starts[rng() % starts.size()];
      const size_t end = std::min(text.find('\n', line), text.size());
      switch (rng() % 6) {
        case 0: {  // a value swapped for a hostile one
          const size_t colon = text.find(": ", line);
          if (colon != std::string::npos && colon < end)
            text.replace(colon + 2, end - colon - 2, hostile[rng() % hostile.size()]);
          break;
        }
        case 1: text.erase(line, end - line); break;                                   // line emptied
        case 2: text.insert(line, text.substr(line, end - line) + "\n"); break;       // line duplicated
        case 3: text.insert(line, std::string(1 + rng() % 3, ' ')); break;            // re-indented
        case 4: text.resize(rng() % text.size()); break;                              // cut short
        default: text.insert(rng() % text.size(), 1, static_cast<char>(rng() % 256));  // a stray byte
      }
    }
    { std::ofstream(path, std::ios::binary | std::ios::trunc) << text; }
    StatusOr<DaemonConfig> c = Status::Error("not loaded");
    try {
      c = LoadDaemonConfig(path.string());
    } catch (const std::exception& e) {
      ADD_FAILURE() << "load threw " << e.what() << " on\n" << text;
      break;
    }
    if (!c.ok()) {
      EXPECT_FALSE(c.status().message().empty()) << text;
      ++refused;
      continue;
    }
    ++loaded;
    Status valid = Status::Error("not validated");
    try {  // Validate reads the sim world and the intrinsics the config names
      valid = c->Validate();
    } catch (const std::exception& e) {
      ADD_FAILURE() << "validate threw " << e.what() << " on\n" << text;
      break;
    }
    if (!valid.ok()) {
      EXPECT_FALSE(valid.message().empty());
      continue;
    }
    ++validated;
    c->monitor.token.clear();
    const std::string yaml = EffectiveConfigYaml(*c);
    { std::ofstream(path, std::ios::binary | std::ios::trunc) << yaml; }
    auto again = LoadDaemonConfig(path.string());
    ASSERT_TRUE(again.ok()) << again.status().message() << "\nfrom\n" << text;
    EXPECT_EQ(EffectiveConfigYaml(*again), yaml) << "from\n" << text;
  }
  fs::remove(path);
  std::printf("3000 mutated configs: %d refused on load, %d loaded (%d of them valid, their effective configs round-trip)\n",
              refused, loaded, validated);
  EXPECT_GT(refused, 300);
  EXPECT_GT(validated, 100);
}

}  // namespace
}  // namespace touchdown

namespace touchdown {
namespace {
namespace audit {
void NumericPaths(const YAML::Node& n, const std::string& path, std::vector<std::string>* out) {
  if (n.IsMap()) {
    for (const auto& kv : n) NumericPaths(kv.second, (path.empty() ? "" : path + ".") + kv.first.Scalar(), out);
  } else if (n.IsScalar()) {
    double v;
    if (YAML::convert<double>::decode(n, v) && n.Scalar() != "true" && n.Scalar() != "false") out->push_back(path);
  }
}
YAML::Node At(YAML::Node root, const std::string& path) {
  YAML::Node n = root;
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    n.reset(n[path.substr(start, dot - start)]);
    if (dot == std::string::npos) return n;
    start = dot + 1;
  }
}
}  // namespace audit

// Issue 25: "every numeric key has a range". Each numeric key of the shipped
// configs, set to 1e9 and to -1e9, must be refused by the mode that uses it
// (a key another mode ignores is refused by the config of its own mode).
TEST(ConfigAudit, EveryNumericKeyHasARange) {
  std::map<std::string, bool> refused;  // "path=value" -> refused by some config
  for (const char* name : {"sim.yaml", "flight.yaml", "replay.yaml"}) {
    auto c = LoadDaemonConfig(std::string(TOUCHDOWN_SOURCE_DIR) + "/config/" + name);
    ASSERT_TRUE(c.ok()) << c.status().message();
    YAML::Node base = YAML::Load(EffectiveConfigYaml(*c));
    base["monitor"]["token"] = "x";
    std::vector<std::string> paths;
    audit::NumericPaths(base, "", &paths);
    for (const std::string& p : paths) {
      for (const char* v : {"1e9", "-1e9"}) {
        YAML::Node m = YAML::Clone(base);
        audit::At(m, p) = YAML::Load(v);
        YAML::Emitter e;
        e << m;
        auto d = LoadDaemonConfig(WriteConfig(e.c_str()));
        bool& r = refused[p + "=" + v];
        r = r || !d.ok() || !d->Validate().ok();
      }
    }
  }
  EXPECT_GT(refused.size(), 180u);  // about 100 numeric keys, each at both extremes
  for (const auto& [key, was] : refused) EXPECT_TRUE(was) << key << " is accepted by every config";
}

}  // namespace
}  // namespace touchdown
