// libFuzzer target for the MAVLink decoder (`make fuzz`). The input's first
// byte picks the decoder (no key; a key, unsigned accepted); the rest is fed
// in chunks whose sizes come from the input itself. Checks the decoder's
// promises: every packet it returns passes the range checks and survives an
// encode/decode round trip unchanged; the counters add up; nothing crashes,
// leaks or reads out of bounds (ASan/UBSan).
#include <cstdlib>

#include "modules/link/mavlink/mavlink.h"

using namespace touchdown::link::mavlink;

namespace {

void Check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  DecoderOptions o;
  if (data[0] & 1) {
    o.key = KeyFromPassphrase("fuzz");
    o.accept_unsigned = true;
  }
  Decoder d(o);
  size_t i = 1, packets = 0;
  while (i < size) {
    const size_t n = std::min<size_t>(1 + data[i] % 64, size - i);
    d.Feed(data + i, n);
    i += n;
    while (auto p = d.Next()) {
      ++packets;
      Check(Valid(p->message) && MessageId(p->message) == p->message_id);
      Check(!p->is_signed || o.key);
      Encoder e(p->system_id, p->component_id);
      e.set_next_sequence(p->seq);
      const auto bytes = e.Encode(p->message, 0, p->version);
      Decoder again;
      again.Feed(bytes.data(), bytes.size());
      auto q = again.Next();
      Check(q && q->message_id == p->message_id && q->seq == p->seq && q->version == p->version &&
            EncodePayload(q->message) == EncodePayload(p->message) && !again.Next());
    }
  }
  const auto& c = d.counters();
  Check(c.bytes == size - 1 && c.frames_ok == packets && c.garbage_bytes <= c.bytes);
  Check(c.signed_ok <= c.frames_ok && c.v1_frames <= c.frames_ok);
  return 0;
}
