// libFuzzer target for the link decoder (`make fuzz`). Feeds the input in
// chunks whose sizes come from the input itself, and checks the decoder's
// promises: every message it returns passes the field checks and survives
// an encode/decode round trip unchanged; the counters add up; nothing
// crashes, leaks or reads out of bounds (ASan/UBSan).
#include <cstdlib>
#include <cstring>

#include "modules/link/protocol.h"

using namespace touchdown::link;

namespace {

bool SameBytes(const Message& a, const Message& b) { return Encode(a) == Encode(b); }

void Check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Decoder d;
  size_t i = 0, frames = 0;
  while (i < size) {
    const size_t chunk = 1 + (data[i] % 64);
    const size_t n = std::min(chunk, size - i);
    d.Feed(data + i, n);
    i += n;
    while (auto m = d.Next()) {
      ++frames;
      Check(std::visit([](const auto& v) { return Valid(v); }, *m));
      Decoder again;
      const auto bytes = Encode(*m);
      again.Feed(bytes.data(), bytes.size());
      auto m2 = again.Next();
      Check(m2.has_value() && SameBytes(*m, *m2) && !again.Next());
    }
  }
  const auto& c = d.counters();
  Check(c.bytes == size && c.frames_ok == frames);
  Check(c.garbage_bytes <= size);
  return 0;
}
