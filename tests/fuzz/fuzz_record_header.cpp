// A record of the session store (record.h): the input's first 512 bytes are a record header,
// the rest its payload. decodeHeader runs on the header as it is and once more with its CRC
// made right (so that the fields behind the CRC are reached); a header it accepts must encode
// back to the same bytes, and its payload (raw_bytes at most 16 MB, payload_bytes there) goes
// through decodePayload, where only StoreError may come out.
#include <cstring>
#include <vector>

#include "store/record.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

constexpr size_t kCrcAt = 140;  // record.h: the header CRC covers bytes [0, 140)
constexpr uint64_t kMaxRaw = 16ull << 20;

void decode(const uint8_t* head, const uint8_t* payload, size_t payload_size) {
  using namespace handscan;
  store::RecordHeader h;
  std::string why;
  const store::HeaderCheck c = store::decodeHeader(head, &h, &why);
  if (c != store::HeaderCheck::kOk) {
    if (why.empty()) fuzz::finding("decodeHeader", "a refusal without a reason");
    return;
  }
  uint8_t again[store::kHeaderBytes];
  store::encodeHeader(h, again);
  if (std::memcmp(again, head, store::kHeaderBytes) != 0)
    fuzz::finding("decodeHeader", "accepted a header that encodes to other bytes");
  if (h.raw_bytes > kMaxRaw || h.payload_bytes > payload_size) return;
  std::vector<uint8_t> pixels(h.raw_bytes);
  fuzz::expectOnly<store::StoreError>("", [&] { store::decodePayload(h, payload, pixels.data()); });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace handscan;
  if (size < store::kHeaderBytes) return 0;
  // Copies, so that ASan sees a read past the header or the payload the input holds.
  std::vector<uint8_t> head(data, data + store::kHeaderBytes);
  std::vector<uint8_t> payload(data + store::kHeaderBytes, data + size);
  decode(head.data(), payload.data(), payload.size());
  const uint32_t crc = store::crc32c(head.data(), kCrcAt);
  std::memcpy(head.data() + kCrcAt, &crc, 4);  // little-endian, as the writer stores it
  decode(head.data(), payload.data(), payload.size());
  return 0;
}
