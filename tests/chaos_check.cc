// td_chaos_check DIR --killed-phase PHASE --killed-after-s S
// Checks `make chaos` (scripts/chaos): DIR/run1 is the fault campaign
// (every scheduled fault injected and judged as expected, the mission ended
// by the injected STATE loss's ABORT); run2 was SIGKILLed mid-search by the
// script (which says in what phase, after how long); run3 restarted on the
// same state dir: it must have continued the snapshot the kill left (not
// quarantined it) and landed on a site the simulator's truth calls safe,
// with no command ever blocked by the envelope. Writes DIR/chaos.md, the
// table of every fault with what was expected, what was seen and the time
// to recover; prints it; exit 0 when every row passed.
#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <string>

namespace {

YAML::Node Load(const std::string& path, std::string* error) {
  try {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot be opened");
    return YAML::Load(std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()));
  } catch (const std::exception& e) {
    *error = path + ": " + e.what();
    return YAML::Node();
  }
}

std::string Num(double v, int digits = 1) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: td_chaos_check DIR [--killed-phase PHASE] [--killed-after-s S]\n");
    return 2;
  }
  const std::string dir = argv[1];
  std::string killed_phase = "?";
  double killed_after_s = -1;
  for (int i = 2; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--killed-phase")) {
      killed_phase = argv[i + 1];
    } else if (!std::strcmp(argv[i], "--killed-after-s")) {
      killed_after_s = std::atof(argv[i + 1]);
    } else {
      std::fprintf(stderr, "td_chaos_check: unknown option %s\n", argv[i]);
      return 2;
    }
  }
  std::ostringstream md;
  bool ok = true;
  auto row = [&](const std::string& fault, const std::string& expected, const std::string& observed, const std::string& recover, bool pass) {
    md << "| " << fault << " | " << expected << " | " << observed << " | " << recover << " | " << (pass ? "pass" : "FAIL") << " |\n";
    ok = ok && pass;
  };
  md << "| fault | expected | observed | recovery (s) | verdict |\n|---|---|---|---|---|\n";

  std::string error;
  const YAML::Node r1 = Load(dir + "/run1/report.json", &error);
  if (!r1) {
    row("run 1 (the fault campaign)", "a report", error, "-", false);
  } else {
    const YAML::Node f = r1["faults"];
    const int rows = f ? static_cast<int>(f["rows"].size()) : 0;
    for (const auto& r : f["rows"]) {
      const std::string at = Num(r["at_s"].as<double>(0), 0);
      const bool pass = r["pass"].as<bool>(false);
      const std::string rec = r["recover_s"].IsNull() ? "-" : Num(r["recover_s"].as<double>(0), 2);
      row(r["fault"].as<std::string>("?") + " at " + at + " s", r["expected"].as<std::string>(""), r["observed"].as<std::string>(""),
          rec, pass);
    }
    const int injected = f ? f["injected"].as<int>(0) : 0, decided = f ? f["decided"].as<int>(0) : 0;
    if (rows == 0 || injected != rows || decided != rows) {
      row("run 1 schedule", "every fault injected and judged", std::to_string(injected) + " injected, " + std::to_string(decided) +
          " judged of " + std::to_string(rows), "-", false);
    }
    const std::string end = r1["end"].as<std::string>("?");
    row("run 1 end", "the mission ends in the injected STATE loss's ABORT", "ended: " + end + " after " +
        Num(r1["mission_s"].as<double>(0), 0) + " s", "-", end == "aborted");
  }

  row("SIGKILL mid-search (run 2)", "killed in box-search or spiral; the snapshot on disk stays loadable",
      "killed in " + killed_phase + " " + Num(killed_after_s, 1) + " s after it started",
      "-", killed_phase == "box-search" || killed_phase == "spiral");

  const YAML::Node r3 = Load(dir + "/run3/report.json", &error);
  if (!r3) {
    row("restart (run 3)", "a report", error, "-", false);
  } else {
    const YAML::Node res = r3["resumed"];
    const int blocks = res["blocks"].as<int>(0), cands = res["candidates"].as<int>(0);
    const std::string quarantined = res["quarantined"].as<std::string>("");
    row("restart (run 3)", "continues the killed run's snapshot: its blocks and certified sites back",
        "resumed " + std::to_string(blocks) + " blocks, " + std::to_string(cands) + " certified sites" +
            (quarantined.empty() ? "" : "; quarantined " + quarantined),
        "-", blocks > 0 && cands > 0 && quarantined.empty());
    const bool landed = r3["landed"].as<bool>(false), safe = r3["landing_site_truth_safe"].as<bool>(false);
    const int blocked = r3["envelope_blocked"].as<int>(-1);
    row("landing (run 3)", "lands on a site the truth calls safe; no command blocked by the envelope",
        std::string(landed ? "landed" : "did not land (" + r3["end"].as<std::string>("?") + ")") + " at E " +
            Num(r3["landing_east_m"].as<double>(0)) + " N " + Num(r3["landing_north_m"].as<double>(0)) +
            (safe ? ", truth-safe" : ", NOT truth-safe") + "; " + std::to_string(blocked) + " blocked",
        Num(r3["mission_s"].as<double>(0), 0), landed && safe && blocked == 0);
  }
  const std::string table = md.str();
  std::ofstream(dir + "/chaos.md") << table;
  std::fputs(table.c_str(), stdout);
  std::printf(ok ? "chaos: OK (table in %s/chaos.md)\n" : "chaos: FAILED (table in %s/chaos.md)\n", dir.c_str());
  return ok ? 0 : 1;
}
