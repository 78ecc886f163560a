// libFuzzer target for the map snapshot loader (`make fuzz`, issue 25): the
// input is a snapshot body; the fuzzer appends its valid checksum, so the
// mutations reach the parser instead of stopping at the checksum (an edited
// file with a recomputed checksum is exactly the threat). Whatever loads
// must score (LandingScorer::UpdateAll, work bounded by the block count) and
// match what the loader said; nothing crashes, hangs, leaks or allocates by
// a bounding box (ASan/UBSan, -rss_limit_mb).
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "map/elevation_map.h"
#include "map/landing.h"
#include "map/snapshot.h"

using namespace touchdown::map;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/td_snapshot_fuzz_" + std::to_string(::getpid()) + ".tdmap";
  std::string body(reinterpret_cast<const char*>(data), size);
  uint64_t h = 1469598103934665603ull;  // FNV-1a, as snapshot.cc
  for (char c : body) {
    h ^= static_cast<uint8_t>(c);
    h *= 1099511628211ull;
  }
  body.append(reinterpret_cast<const char*>(&h), sizeof(h));
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(body.data(), static_cast<std::streamsize>(body.size()));
  }
  MapOptions o;
  o.max_blocks = 2000;
  ElevationMap map(o);
  auto r = LoadSnapshot(path, &map, nullptr);
  if (r.ok()) {
    if (map.block_count() != r->blocks) std::abort();
    LandingScorer scorer(map, {});
    scorer.UpdateAll();
    if (scorer.candidate_count() > map.block_count()) std::abort();
  } else if (map.block_count() != 0) {
    std::abort();  // a refused snapshot leaves the map as it was (empty)
  }
  return 0;
}
