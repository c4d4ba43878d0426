// One record of the session store: a fixed 512-byte header followed by the frame's payload,
// the whole padded to 4 KiB (docs/session-format.md). Raw records of one camera all have the
// same stride, so a reader can map a segment file as an array of records.
//
// Header, little-endian, at fixed offsets (kHeaderBytes in all; the rest is zero):
//     0  char[8]  magic "HSCANREC"        8  u32 format version (1)   12 u32 header bytes (512)
//    16  u64 set seq (trigger)            24  u32 camera (rig index)   28 u32 frame status
//    32  u64 camera frame id              40  i64 camera timestamp, ns 48 i64 host timestamp, ns
//    56  i64 trigger time, ns (host)      64  u32 pixel format         68 u32 width
//    72  u32 height                       76  u32 codec (0 raw, 1 lz4-planes)
//    80  u64 payload bytes (stored)       88  u64 raw bytes (decoded)  96 u64 record bytes (stride)
//   104  char[32] camera name            136  u32 payload CRC32C      140 u32 header CRC32C
// The header CRC covers bytes [0, 140); the payload CRC covers the stored payload.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/frame.h"

namespace handscan::store {

constexpr uint32_t kFormatVersion = 1;
constexpr size_t kHeaderBytes = 512;
constexpr size_t kRecordAlign = 4096;  // records start and end on 4 KiB (O_DIRECT, page size)
constexpr char kMagic[8] = {'H', 'S', 'C', 'A', 'N', 'R', 'E', 'C'};

// Bad input from a store file or a store option; the message names the file and the field.
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// raw: the pixels as captured. lz4: a Bayer mosaic split into its four colour planes
// (R, G on red rows, G on blue rows, B; each width/2 × height/2) laid one after another, then
// LZ4-compressed as one block; other pixel formats are compressed as they are.
enum class Codec : uint32_t { kRaw = 0, kLz4 = 1 };
const char* toString(Codec codec);
bool parseCodec(const std::string& name, Codec* codec);

struct RecordHeader {
  uint64_t seq = 0;
  uint32_t camera = 0;
  FrameStatus status = FrameStatus::kOk;
  uint64_t frame_id = 0;
  int64_t camera_timestamp_ns = 0;
  int64_t host_timestamp_ns = 0;
  int64_t trigger_ns = 0;
  PixelFormat format = PixelFormat::kBayerRG8;
  uint32_t width = 0, height = 0;
  Codec codec = Codec::kRaw;
  uint64_t payload_bytes = 0;
  uint64_t raw_bytes = 0;
  uint64_t record_bytes = 0;
  std::string camera_name;  // at most 31 bytes are stored
  uint32_t payload_crc = 0;
};

// Bytes a record of `payload_bytes` takes on disk, header and padding included.
constexpr uint64_t recordBytes(uint64_t payload_bytes) {
  return (kHeaderBytes + payload_bytes + kRecordAlign - 1) / kRecordAlign * kRecordAlign;
}

// Writes the 512-byte header (CRC filled in) into `out`.
void encodeHeader(const RecordHeader& h, uint8_t* out);

enum class HeaderCheck { kOk, kNoMagic, kBadCrc, kBadField };
// Parses a header; anything but kOk leaves `h` unspecified. `why` names the bad field.
HeaderCheck decodeHeader(const uint8_t* in, RecordHeader* h, std::string* why = nullptr);

uint32_t crc32c(const uint8_t* data, size_t bytes, uint32_t crc = 0);

// Payload coding. encode() appends to `out`; decode() fills `pixels` (raw_bytes of them) and
// throws StoreError when the payload does not decode to the size the header says.
void encodePayload(Codec codec, PixelFormat format, int width, int height, const uint8_t* pixels,
                   size_t bytes, std::vector<uint8_t>* out);
void decodePayload(const RecordHeader& h, const uint8_t* payload, uint8_t* pixels);

}  // namespace handscan::store
