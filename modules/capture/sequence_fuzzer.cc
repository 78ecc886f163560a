// libFuzzer target for the sequence text files (`make fuzz`, issue 25):
// frames.csv, gpsins.csv, camera.yaml and TUM trajectories, one parser per
// input chosen by its first byte. Whatever parses must satisfy what the
// parser promises (frames increasing in index and time, finite samples,
// a valid camera); nothing crashes, hangs or reads out of bounds.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <string>

#include "modules/capture/sequence.h"

using namespace touchdown;

namespace {
void Check(bool ok) {
  if (!ok) std::abort();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static const std::string path = "/tmp/td_sequence_fuzz_" + std::to_string(::getpid());
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  }
  switch (data[0] % 4) {
    case 0: {
      auto f = ReadFramesCsv(path);
      if (f.ok()) {
        Check(!f->empty());
        for (size_t k = 1; k < f->size(); ++k) Check((*f)[k].index > (*f)[k - 1].index && (*f)[k - 1].timestamp < (*f)[k].timestamp);
        for (const auto& r : *f) Check(r.index >= 0);
      }
      break;
    }
    case 1: {
      auto g = ReadGpsInsCsv(path);
      if (g.ok()) {
        for (const auto& s : *g) Check(std::isfinite(s.timestamp.seconds()) && std::isfinite(s.position.lat_deg) && std::isfinite(s.position.lon_deg));
      }
      break;
    }
    case 2: {
      auto c = ReadCameraYaml(path);
      if (c.ok()) Check(c->camera.width() > 0 && c->camera.height() > 0 && c->camera.K().allFinite());
      break;
    }
    case 3: {
      auto t = ReadTum(path);
      if (t.ok()) {
        for (const auto& p : *t) Check(p.world_from_cam.IsFinite());
      }
      break;
    }
  }
  return 0;
}
