// td_soak_check REPORT.json [--min-mission-s S] [--warmup-fraction F] [--max-rss-growth G] [--max-queue Q]
// Checks a soak mission's report (make soak): it ran for the simulated time
// asked; after the warm-up (the first F of it) the resident-memory level —
// the median of each quarter of the rest — stayed within G of the first
// quarter's and no sample exceeded it by 2G; every stage's deepest queue
// stayed within Q; every fault the mission injected (its STATE dropouts)
// was judged as expected. Prints the figures; exit 0 when all hold.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: td_soak_check REPORT.json [--min-mission-s S] [--warmup-fraction F] [--max-rss-growth G] [--max-queue Q]\n");
    return 2;
  }
  double min_mission_s = 7000, warmup = 0.25, max_growth = 0.10, max_queue = 16;
  for (int i = 2; i + 1 < argc; i += 2) {
    const double v = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--min-mission-s")) min_mission_s = v;
    else if (!std::strcmp(argv[i], "--warmup-fraction")) warmup = v;
    else if (!std::strcmp(argv[i], "--max-rss-growth")) max_growth = v;
    else if (!std::strcmp(argv[i], "--max-queue")) max_queue = v;
    else {
      std::fprintf(stderr, "td_soak_check: unknown option %s\n", argv[i]);
      return 2;
    }
  }
  YAML::Node r;
  try {
    std::ifstream in(argv[1], std::ios::binary);
    if (!in) throw std::runtime_error("cannot be opened");
    r = YAML::Load(std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "td_soak_check: %s: %s\n", argv[1], e.what());
    return 2;
  }
  bool ok = true;
  auto fail = [&](const std::string& what) {
    std::printf("FAIL: %s\n", what.c_str());
    ok = false;
  };
  const double mission_s = r["mission_s"].as<double>(0);
  std::printf("mission: %.0f s simulated, %d frames, final phase %s, %d sites rejected by the operator\n", mission_s,
              r["frames"].as<int>(0), r["final_phase"].as<std::string>("?").c_str(), r["operator_rejections"].as<int>(0));
  if (mission_s < min_mission_s) fail("the mission ended after " + std::to_string(mission_s) + " s (< " + std::to_string(min_mission_s) + ")");
  std::vector<std::pair<double, double>> rss;
  for (const auto& s : r["resources"]["rss_mb"]) rss.emplace_back(s[0].as<double>(), s[1].as<double>());
  // The level after the warm-up: the median of each quarter of the rest of
  // the run (single samples catch transient buffers: a snapshot being
  // written, a raster), each within G of the first quarter's; and no sample
  // beyond 2G (no runaway).
  if (rss.size() < 16) {
    fail("too few memory samples (" + std::to_string(rss.size()) + ")");
  } else {
    const double t_end = rss.back().first, t_warm = warmup * t_end;
    std::vector<std::vector<double>> quarters(4);
    double peak = 0;
    for (const auto& [t, mb] : rss) {
      if (t < t_warm) continue;
      const int q = std::min(3, static_cast<int>(4 * (t - t_warm) / std::max(1e-9, t_end - t_warm)));
      quarters[q].push_back(mb);
      peak = std::max(peak, mb);
    }
    std::vector<double> med;
    for (auto& q : quarters) {
      if (q.empty()) continue;
      std::nth_element(q.begin(), q.begin() + q.size() / 2, q.end());
      med.push_back(q[q.size() / 2]);
    }
    std::printf("resident memory: %.1f MB at start; after the warm-up (%.0f s) quarter medians", rss.front().second, t_warm);
    for (double m : med) std::printf(" %.1f", m);
    std::printf(" MB, peak %.1f MB\n", peak);
    if (med.size() < 4) {
      fail("memory samples do not cover the run");
    } else {
      for (size_t k = 1; k < med.size(); ++k) {
        if (med[k] > med[0] * (1 + max_growth)) fail("memory level grew by more than " + std::to_string(100 * max_growth) + " % after the warm-up");
      }
      if (peak > med[0] * (1 + 2 * max_growth)) fail("a memory peak exceeded the level by more than " + std::to_string(200 * max_growth) + " %");
      std::printf("memory level change after the warm-up: %+.1f %% (last quarter vs first), peak %+.1f %%\n", 100 * (med[3] / med[0] - 1),
                  100 * (peak / med[0] - 1));
    }
  }
  for (const auto& st : r["stages"]) {
    const std::string name = st.first.as<std::string>();
    const double q = st.second["max_queue"].as<double>(0), errors = st.second["errors"].as<double>(0);
    std::printf("stage %-9s items %8.0f  mean %6.2f ms  max %7.1f ms  drops %7.0f  errors %4.0f  deepest queue %3.0f\n", name.c_str(),
                st.second["items"].as<double>(0), st.second["ms"].as<double>(0), st.second["max_ms"].as<double>(0),
                st.second["drops"].as<double>(0), errors, q);
    if (q > max_queue) fail("stage " + name + ": queue reached " + std::to_string(q) + " (bound " + std::to_string(max_queue) + ")");
  }
  // The soak's STATE dropouts (sim.faults): every one injected must have held and flown on,
  // never aborted. Their timing is make chaos's to judge (4x, paced): here, at 20x on two
  // saturated cores, each wall millisecond of thread scheduling is 20 simulated ones.
  if (const YAML::Node f = r["faults"]) {
    int injected = 0, timely = 0;
    for (const auto& row : f["rows"]) {
      if (!row["decided"].as<bool>(false)) continue;
      ++injected;
      timely += row["pass"].as<bool>(false);
      const std::string what = row["fault"].as<std::string>("?") + " at " + std::to_string(row["at_s"].as<double>(0)) + " s";
      std::printf("  %s: %s\n", what.c_str(), row["observed"].as<std::string>("").c_str());
      if (!row["held"].as<bool>(false) || row["aborted"].as<bool>(true) || !row["resumed"].as<bool>(false)) {
        fail(what + ": did not hold and fly on");
      }
    }
    std::printf("faults: %d STATE dropouts, each held and flew on; %d within make chaos's timing\n", injected, timely);
    if (injected == 0) fail("no fault was injected");
  }
  std::printf(ok ? "soak: OK\n" : "soak: FAILED\n");
  return ok ? 0 : 1;
}
