#include "store/record.h"

#include <lz4.h>

#include <array>
#include <cstring>
#ifdef __x86_64__
#include <nmmintrin.h>
#endif

#include "core/enum_names.h"

namespace handscan::store {

constexpr EnumName<Codec> kCodecNames[] = {{Codec::kRaw, "raw"}, {Codec::kLz4, "lz4"}};

const char* toString(Codec c) {
  return nameIn(kCodecNames, c);
}

bool parseCodec(const std::string& name, Codec* c) {
  return parseByName(name, kCodecNames, c);
}

namespace {

// CRC32C (Castagnoli, reflected 0x82F63B78), as iSCSI, ext4 and Btrfs use it.
std::array<uint32_t, 256> makeTable() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k)
      c = c & 1 ? (c >> 1) ^ 0x82F63B78u : c >> 1;
    t[i] = c;
  }
  return t;
}

uint32_t crcTable(const uint8_t* p, size_t n, uint32_t crc) {
  static const std::array<uint32_t, 256> table = makeTable();
  for (size_t i = 0; i < n; ++i)
    crc = table[(crc ^ p[i]) & 0xFF] ^ (crc >> 8);
  return crc;
}

#ifdef __x86_64__
// The SSE4.2 instruction, 8 bytes at a time (one stream: about 8 bytes per 3 cycles, several
// times the disk's rate, so not worth interleaving).
__attribute__((target("sse4.2"))) uint32_t crcHardware(const uint8_t* p, size_t n, uint32_t crc) {
  uint64_t c = crc;
  while (n && (reinterpret_cast<uintptr_t>(p) & 7)) {
    c = _mm_crc32_u8(static_cast<uint32_t>(c), *p++);
    --n;
  }
  for (; n >= 8; n -= 8, p += 8) {
    uint64_t v;
    std::memcpy(&v, p, 8);
    c = _mm_crc32_u64(c, v);
  }
  for (; n; --n)
    c = _mm_crc32_u8(static_cast<uint32_t>(c), *p++);
  return static_cast<uint32_t>(c);
}
#endif

template <typename T>
void put(uint8_t* out, size_t offset, T v) {
  std::memcpy(out + offset, &v, sizeof v);  // x86-64 and aarch64 Linux: little-endian
}
template <typename T>
T get(const uint8_t* in, size_t offset) {
  T v;
  std::memcpy(&v, in + offset, sizeof v);
  return v;
}

constexpr size_t kPayloadCrcAt = 136, kHeaderCrcAt = 140;
constexpr uint32_t kMaxSide = 16384;  // a camera's largest width or height (daemon_config)

bool bayerPlanes(PixelFormat f, int w, int h) {
  return f == PixelFormat::kBayerRG8 && w % 2 == 0 && h % 2 == 0;
}

}  // namespace

uint32_t crc32c(const uint8_t* data, size_t bytes, uint32_t crc) {
  crc = ~crc;
#ifdef __x86_64__
  static const bool hw = __builtin_cpu_supports("sse4.2");
  crc = hw ? crcHardware(data, bytes, crc) : crcTable(data, bytes, crc);
#else
  crc = crcTable(data, bytes, crc);
#endif
  return ~crc;
}

void encodeHeader(const RecordHeader& h, uint8_t* out) {
  std::memset(out, 0, kHeaderBytes);
  std::memcpy(out, kMagic, 8);
  put<uint32_t>(out, 8, kFormatVersion);
  put<uint32_t>(out, 12, kHeaderBytes);
  put<uint64_t>(out, 16, h.seq);
  put<uint32_t>(out, 24, h.camera);
  put<uint32_t>(out, 28, static_cast<uint32_t>(h.status));
  put<uint64_t>(out, 32, h.frame_id);
  put<int64_t>(out, 40, h.camera_timestamp_ns);
  put<int64_t>(out, 48, h.host_timestamp_ns);
  put<int64_t>(out, 56, h.trigger_ns);
  put<uint32_t>(out, 64, static_cast<uint32_t>(h.format));
  put<uint32_t>(out, 68, h.width);
  put<uint32_t>(out, 72, h.height);
  put<uint32_t>(out, 76, static_cast<uint32_t>(h.codec));
  put<uint64_t>(out, 80, h.payload_bytes);
  put<uint64_t>(out, 88, h.raw_bytes);
  put<uint64_t>(out, 96, h.record_bytes);
  std::memcpy(out + 104, h.camera_name.data(), std::min<size_t>(h.camera_name.size(), 31));
  put<uint32_t>(out, kPayloadCrcAt, h.payload_crc);
  put<uint32_t>(out, kHeaderCrcAt, crc32c(out, kHeaderCrcAt));
}

HeaderCheck decodeHeader(const uint8_t* in, RecordHeader* h, std::string* why) {
  auto bad = [&](HeaderCheck c, const std::string& w) {
    if (why) *why = w;
    return c;
  };
  if (std::memcmp(in, kMagic, 8) != 0) return bad(HeaderCheck::kNoMagic, "no record magic");
  if (get<uint32_t>(in, kHeaderCrcAt) != crc32c(in, kHeaderCrcAt))
    return bad(HeaderCheck::kBadCrc, "header CRC mismatch");
  const uint32_t version = get<uint32_t>(in, 8);
  if (version != kFormatVersion)
    return bad(HeaderCheck::kBadField, "version: expected " + std::to_string(kFormatVersion) +
                                           " (got " + std::to_string(version) + ")");
  if (get<uint32_t>(in, 12) != kHeaderBytes)
    return bad(HeaderCheck::kBadField,
               "header bytes: expected 512 (got " + std::to_string(get<uint32_t>(in, 12)) + ")");
  h->seq = get<uint64_t>(in, 16);
  h->camera = get<uint32_t>(in, 24);
  const uint32_t status = get<uint32_t>(in, 28);
  if (status > static_cast<uint32_t>(FrameStatus::kDropped))
    return bad(HeaderCheck::kBadField, "frame status: " + std::to_string(status));
  h->status = static_cast<FrameStatus>(status);
  h->frame_id = get<uint64_t>(in, 32);
  h->camera_timestamp_ns = get<int64_t>(in, 40);
  h->host_timestamp_ns = get<int64_t>(in, 48);
  h->trigger_ns = get<int64_t>(in, 56);
  const uint32_t format = get<uint32_t>(in, 64);
  if (format > static_cast<uint32_t>(PixelFormat::kRGB8))
    return bad(HeaderCheck::kBadField, "pixel format: " + std::to_string(format));
  h->format = static_cast<PixelFormat>(format);
  h->width = get<uint32_t>(in, 68);
  h->height = get<uint32_t>(in, 72);
  // As large as a camera may be configured: a crafted header cannot make a reader allocate
  // gigabytes before it finds the record does not fit its file. The writer stores no frame of
  // no pixels (a missing camera has no record), so neither side is 0.
  if (h->width > kMaxSide || h->height > kMaxSide)
    return bad(HeaderCheck::kBadField,
               "size: at most " + std::to_string(kMaxSide) + "x" + std::to_string(kMaxSide) +
                   " (got " + std::to_string(h->width) + "x" + std::to_string(h->height) + ")");
  if (h->width == 0 || h->height == 0)
    return bad(HeaderCheck::kBadField, "size: at least 1x1 (got " + std::to_string(h->width) + "x" +
                                           std::to_string(h->height) + ")");
  const uint32_t codec = get<uint32_t>(in, 76);
  if (codec > static_cast<uint32_t>(Codec::kLz4))
    return bad(HeaderCheck::kBadField, "codec: " + std::to_string(codec));
  h->codec = static_cast<Codec>(codec);
  h->payload_bytes = get<uint64_t>(in, 80);
  h->raw_bytes = get<uint64_t>(in, 88);
  h->record_bytes = get<uint64_t>(in, 96);
  const uint64_t expect_raw =
      static_cast<uint64_t>(h->width) * h->height * bytesPerPixel(h->format);
  if (h->raw_bytes != expect_raw)
    return bad(HeaderCheck::kBadField, "raw bytes: expected " + std::to_string(expect_raw) +
                                           " (got " + std::to_string(h->raw_bytes) + ")");
  if (h->codec == Codec::kRaw && h->payload_bytes != h->raw_bytes)
    return bad(HeaderCheck::kBadField, "payload bytes: a raw record stores its " +
                                           std::to_string(h->raw_bytes) + " raw bytes (got " +
                                           std::to_string(h->payload_bytes) + ")");
  if (h->codec == Codec::kLz4 &&
      h->payload_bytes > static_cast<uint64_t>(LZ4_compressBound(static_cast<int>(h->raw_bytes))))
    return bad(HeaderCheck::kBadField, "payload bytes: more than lz4 makes of " +
                                           std::to_string(h->raw_bytes) + " bytes (got " +
                                           std::to_string(h->payload_bytes) + ")");
  if (h->record_bytes != recordBytes(h->payload_bytes))
    return bad(HeaderCheck::kBadField, "record bytes: " + std::to_string(h->record_bytes));
  const char* name = reinterpret_cast<const char*>(in + 104);
  h->camera_name.assign(name, strnlen(name, 31));
  // The rest of the name field and bytes 144..511 are zero when written: the CRC does not cover
  // the latter, so they are checked here (a record changed there is not the one written).
  for (size_t i = 104 + h->camera_name.size(); i < 136; ++i)
    if (in[i] != 0) return bad(HeaderCheck::kBadField, "camera name: bytes after its end not zero");
  for (size_t i = kHeaderCrcAt + 4; i < kHeaderBytes; ++i)
    if (in[i] != 0)
      return bad(HeaderCheck::kBadField,
                 "reserved bytes 144..511: byte " + std::to_string(i) + " is not zero");
  h->payload_crc = get<uint32_t>(in, kPayloadCrcAt);
  return HeaderCheck::kOk;
}

void encodePayload(Codec codec, PixelFormat format, int width, int height, const uint8_t* pixels,
                   size_t bytes, std::vector<uint8_t>* out) {
  if (codec == Codec::kRaw) {
    out->insert(out->end(), pixels, pixels + bytes);
    return;
  }
  const uint8_t* src = pixels;
  std::vector<uint8_t> planes;
  if (bayerPlanes(format, width, height)) {
    // R, G(red rows), G(blue rows), B: each plane is smoother than the mosaic.
    planes.resize(bytes);
    const size_t hw = static_cast<size_t>(width / 2), hh = static_cast<size_t>(height / 2);
    uint8_t* p[4] = {planes.data(), planes.data() + hw * hh, planes.data() + 2 * hw * hh,
                     planes.data() + 3 * hw * hh};
    for (size_t y = 0; y < hh; ++y) {
      const uint8_t* r0 = pixels + (2 * y) * static_cast<size_t>(width);
      const uint8_t* r1 = r0 + width;
      for (size_t x = 0; x < hw; ++x) {
        *p[0]++ = r0[2 * x];
        *p[1]++ = r0[2 * x + 1];
        *p[2]++ = r1[2 * x];
        *p[3]++ = r1[2 * x + 1];
      }
    }
    src = planes.data();
  }
  const size_t base = out->size();
  out->resize(base + static_cast<size_t>(LZ4_compressBound(static_cast<int>(bytes))));
  const int n = LZ4_compress_default(reinterpret_cast<const char*>(src),
                                     reinterpret_cast<char*>(out->data() + base),
                                     static_cast<int>(bytes), static_cast<int>(out->size() - base));
  if (n <= 0) throw StoreError("lz4: compression failed");
  out->resize(base + static_cast<size_t>(n));
}

void decodePayload(const RecordHeader& h, const uint8_t* payload, uint8_t* pixels) {
  if (h.codec == Codec::kRaw) {
    if (h.payload_bytes != h.raw_bytes)
      throw StoreError("payload bytes: expected " + std::to_string(h.raw_bytes) + " (got " +
                       std::to_string(h.payload_bytes) + ")");
    std::memcpy(pixels, payload, h.raw_bytes);
    return;
  }
  const bool split = bayerPlanes(h.format, static_cast<int>(h.width), static_cast<int>(h.height));
  std::vector<uint8_t> planes(split ? h.raw_bytes : 0);
  uint8_t* dst = split ? planes.data() : pixels;
  const int n =
      LZ4_decompress_safe(reinterpret_cast<const char*>(payload), reinterpret_cast<char*>(dst),
                          static_cast<int>(h.payload_bytes), static_cast<int>(h.raw_bytes));
  if (n < 0 || static_cast<uint64_t>(n) != h.raw_bytes)
    throw StoreError("lz4 payload: decodes to " + std::to_string(n) + " bytes, expected " +
                     std::to_string(h.raw_bytes));
  if (!split) return;
  const size_t w = h.width, hw = w / 2, hh = h.height / 2;
  const uint8_t* p[4] = {planes.data(), planes.data() + hw * hh, planes.data() + 2 * hw * hh,
                         planes.data() + 3 * hw * hh};
  for (size_t y = 0; y < hh; ++y) {
    uint8_t* r0 = pixels + (2 * y) * w;
    uint8_t* r1 = r0 + w;
    for (size_t x = 0; x < hw; ++x) {
      r0[2 * x] = *p[0]++;
      r0[2 * x + 1] = *p[1]++;
      r1[2 * x] = *p[2]++;
      r1[2 * x + 1] = *p[3]++;
    }
  }
}

}  // namespace handscan::store
