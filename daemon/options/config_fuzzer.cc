// libFuzzer target for touchdownd's config reader (`make fuzz`, issue 25):
// any bytes as a config file. Loading either succeeds or names the
// problem; nothing throws, crashes or hangs; a config that loads and
// validates prints an effective config that loads back to itself.
// (td_options_test's ConfigFuzz is the deterministic version in ctest.)
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "daemon/options/daemon_config.h"

using namespace touchdown;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/td_config_fuzz_" + std::to_string(::getpid()) + ".yaml";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  auto c = LoadDaemonConfig(path);
  if (!c.ok()) {
    if (c.status().message().empty()) std::abort();
    return 0;
  }
  if (!c->Validate().ok()) return 0;
  c->monitor.token.clear();  // printed masked
  const std::string yaml = EffectiveConfigYaml(*c);
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << yaml;
  }
  auto again = LoadDaemonConfig(path);
  if (!again.ok() || EffectiveConfigYaml(*again) != yaml) std::abort();
  return 0;
}
