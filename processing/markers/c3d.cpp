#include "processing/markers/c3d.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

namespace handscan {
namespace {

namespace fs = std::filesystem;

constexpr size_t kBlockBytes = 512;
constexpr uint8_t kDataFormatKey = 0x50;  // 'P': 3-D points with analog samples
constexpr uint8_t kIntelProcessor = 84;   // 83 + processor type 1
constexpr size_t kMaxArrayDim = 255;      // parameter dimensions are unsigned bytes
constexpr size_t kMaxParameterBlocks = 255;
constexpr size_t kMaxEntryOffset = 32767;  // the "offset to next" word is signed 16-bit
constexpr size_t kMaxPoints = 32767;       // POINT:USED and header word 2 are 16-bit words
// The guide's default: POINT:FRAMES is an unsigned 16-bit integer below 65535 and a float from
// there on (header word 5 then saturates at 65535). A float counts exactly up to 2^24.
constexpr size_t kFloatFrameCountFrom = 65535;
constexpr size_t kMaxFrames = size_t{1} << 24;
constexpr size_t kPointBytes = 16;  // x, y, z, residual word: four float32
// POINT:SCALE is the integer-format resolution (max coordinate / 32000 per the guide) and the
// unit of the residual byte, so it must also fit the largest residual in 255 steps. The floor
// keeps it a sensible resolution when everything is near zero or invalid.
constexpr double kMinScaleMm = 1e-3;

enum Type : int8_t { kChar = -1, kByte = 1, kInt16 = 2, kFloat = 4 };

void putU16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v & 0xff);
  p[1] = static_cast<uint8_t>(v >> 8);
}
void putF32(uint8_t* p, float v) {
  const uint32_t u = std::bit_cast<uint32_t>(v);
  putU16(p, static_cast<uint16_t>(u & 0xffff));
  putU16(p + 2, static_cast<uint16_t>(u >> 16));
}
uint16_t getU16(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (p[1] << 8));
}
float getF32(const uint8_t* p) {
  return std::bit_cast<float>(static_cast<uint32_t>(getU16(p)) |
                              (static_cast<uint32_t>(getU16(p + 2)) << 16));
}

// Little-endian whatever the host, so files are the same on every machine.
class ByteWriter {
 public:
  void u8(uint8_t v) { bytes_.push_back(v); }
  void i8(int v) { u8(static_cast<uint8_t>(static_cast<int8_t>(v))); }
  void u16(uint16_t v) {
    bytes_.resize(bytes_.size() + 2);
    putU16(&bytes_[bytes_.size() - 2], v);
  }
  void f32(float v) {
    bytes_.resize(bytes_.size() + 4);
    putF32(&bytes_[bytes_.size() - 4], v);
  }
  void text(std::string_view s) { bytes_.insert(bytes_.end(), s.begin(), s.end()); }
  void append(const ByteWriter& other) {
    bytes_.insert(bytes_.end(), other.bytes_.begin(), other.bytes_.end());
  }
  void zerosTo(size_t size) { bytes_.resize(std::max(size, bytes_.size()), 0); }
  void padToBlock() { zerosTo((bytes_.size() + kBlockBytes - 1) / kBlockBytes * kBlockBytes); }
  size_t size() const { return bytes_.size(); }
  std::vector<uint8_t>& bytes() { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};

struct Value {
  Type type;
  std::vector<size_t> dims;  // empty for a scalar; first dimension varies fastest (FORTRAN order)
  ByteWriter data;
};

Value int16Value(uint16_t v) {
  Value value{kInt16, {}, {}};
  value.data.u16(v);
  return value;
}
Value floatValue(float v) {
  Value value{kFloat, {}, {}};
  value.data.f32(v);
  return value;
}
// A char array [width, count] of space-padded strings; width >= 1 because a 0 dimension is
// read as "no data" by some readers.
Value stringsValue(const std::vector<std::string>& strings, size_t begin, size_t end) {
  size_t width = 1;
  for (size_t i = begin; i < end; ++i)
    width = std::max(width, strings[i].size());
  Value value{kChar, {width, end - begin}, {}};
  for (size_t i = begin; i < end; ++i) {
    value.data.text(strings[i]);
    value.data.text(std::string(width - strings[i].size(), ' '));
  }
  return value;
}
Value stringValue(std::string_view s) {
  Value value{kChar, {s.size()}, {}};
  value.data.text(s);
  return value;
}

// The parameter section: a 4-byte header, then group and parameter records, each with an
// "offset to next" word counted from that word; the record whose offset is 0 ends the section.
class ParameterSectionWriter {
 public:
  ParameterSectionWriter() {
    // Bytes 1-2 are ignored by readers; (1, 0x50) is what ADTech parameter files had there.
    out_.u8(1);
    out_.u8(kDataFormatKey);
    out_.u8(0);  // block count, known in finish()
    out_.u8(kIntelProcessor);
  }

  void group(int id, std::string_view name, std::string_view description) {
    ByteWriter body;
    body.u8(static_cast<uint8_t>(description.size()));
    body.text(description);
    record(name, -id, false, body, name);
  }

  // Returns the position of the value's data in the section, for values patched later.
  // `field` names the input that made the value, for the error when it is too big.
  size_t parameter(int group_id, std::string_view name, bool locked, const Value& value,
                   std::string_view description, std::string_view field) {
    ByteWriter body;
    body.i8(value.type);
    body.u8(static_cast<uint8_t>(value.dims.size()));
    for (size_t d : value.dims)
      body.u8(static_cast<uint8_t>(d));
    const size_t data_at = body.size();
    body.append(value.data);
    body.u8(static_cast<uint8_t>(description.size()));
    body.text(description);
    return record(name, group_id, locked, body, field) + data_at;
  }

  void patchU16(size_t pos, uint16_t v) { putU16(&out_.bytes()[pos], v); }

  size_t blocks() const { return (out_.size() + kBlockBytes - 1) / kBlockBytes; }

  std::vector<uint8_t> finish() {
    patchU16(last_offset_at_, 0);
    out_.bytes()[2] = static_cast<uint8_t>(blocks());
    out_.padToBlock();
    return std::move(out_.bytes());
  }

 private:
  // Returns the position of the body.
  size_t record(std::string_view name, int id, bool locked, const ByteWriter& body,
                std::string_view field) {
    const size_t offset = 2 + body.size();
    if (offset > kMaxEntryOffset)
      throw std::invalid_argument(std::string(field) + ": needs " + std::to_string(offset) +
                                  " bytes in one C3D parameter, which holds at most " +
                                  std::to_string(kMaxEntryOffset));
    const int len = static_cast<int>(name.size());
    out_.i8(locked ? -len : len);  // a negative length marks a locked record
    out_.i8(id);
    out_.text(name);
    last_offset_at_ = out_.size();
    out_.u16(static_cast<uint16_t>(offset));
    const size_t body_at = out_.size();
    out_.append(body);
    return body_at;
  }

  ByteWriter out_;
  size_t last_offset_at_ = 0;
};

std::string inQuotes(std::string_view s) {
  return "'" + std::string(s) + "'";
}

void checkText(const std::string& field, const std::string& s, bool is_label) {
  if (s.size() > kMaxArrayDim)
    throw std::invalid_argument(field + ": " + std::to_string(s.size()) +
                                " bytes, C3D strings hold at most 255");
  for (unsigned char c : s)
    if (c < 0x20 || c == 0x7f)
      throw std::invalid_argument(field + ": " + inQuotes(s) + " has a control character");
  if (!is_label) return;
  if (s.empty()) throw std::invalid_argument(field + ": empty label");
  if (s.front() == ' ' || s.back() == ' ')
    throw std::invalid_argument(field + ": " + inQuotes(s) +
                                " has leading or trailing spaces, which C3D padding loses");
}

void validate(const C3dTrajectories& d) {
  if (!(d.frame_rate_hz > 0) || !std::isfinite(static_cast<float>(d.frame_rate_hz)))
    throw std::invalid_argument("frame_rate_hz: must be > 0, got " +
                                std::to_string(d.frame_rate_hz));
  if (d.labels.empty()) throw std::invalid_argument("labels: no points to write");
  if (d.labels.size() > kMaxPoints)
    throw std::invalid_argument("labels: " + std::to_string(d.labels.size()) +
                                " points, C3D holds at most " + std::to_string(kMaxPoints));
  std::set<std::string_view> seen;
  for (size_t i = 0; i < d.labels.size(); ++i) {
    const std::string field = "labels[" + std::to_string(i) + "]";
    checkText(field, d.labels[i], true);
    // Readers look trajectories up by label.
    if (!seen.insert(d.labels[i]).second)
      throw std::invalid_argument(field + ": duplicate label " + inQuotes(d.labels[i]));
  }
  if (!d.descriptions.empty() && d.descriptions.size() != d.labels.size())
    throw std::invalid_argument("descriptions: " + std::to_string(d.descriptions.size()) +
                                " entries for " + std::to_string(d.labels.size()) +
                                " labels (give one per label or none)");
  for (size_t i = 0; i < d.descriptions.size(); ++i)
    checkText("descriptions[" + std::to_string(i) + "]", d.descriptions[i], false);
  if (d.frames.empty()) throw std::invalid_argument("frames: no frames to write");
  if (d.frames.size() > kMaxFrames)
    throw std::invalid_argument("frames: " + std::to_string(d.frames.size()) +
                                " frames, more than the C3D frame count holds exactly (" +
                                std::to_string(kMaxFrames) + ")");
  for (size_t f = 0; f < d.frames.size(); ++f) {
    if (d.frames[f].size() != d.labels.size())
      throw std::invalid_argument(
          "frames[" + std::to_string(f) + "]: " + std::to_string(d.frames[f].size()) +
          " points, expected " + std::to_string(d.labels.size()) + " (one per label)");
    for (size_t p = 0; p < d.frames[f].size(); ++p) {
      const C3dTrajectories::Point& pt = d.frames[f][p];
      if (!pt.valid) continue;
      const std::string field = "frames[" + std::to_string(f) + "][" + std::to_string(p) + "]";
      for (double v : {pt.x, pt.y, pt.z})
        if (!std::isfinite(static_cast<float>(v)))
          throw std::invalid_argument(field + ": position " + std::to_string(v) +
                                      " mm is not a finite float (mark the point invalid)");
      if (!(pt.residual >= 0) || !std::isfinite(pt.residual))
        throw std::invalid_argument(field + ".residual: must be >= 0 for a valid point, got " +
                                    std::to_string(pt.residual));
      if (pt.camera_mask < 0 || pt.camera_mask > 0x7f)
        throw std::invalid_argument(field + ".camera_mask: " + std::to_string(pt.camera_mask) +
                                    " does not fit C3D's 7 camera bits (0-127)");
    }
  }
}

float pointScale(const C3dTrajectories& d) {
  double max_coord = 0, max_residual = 0;
  for (const auto& frame : d.frames)
    for (const auto& pt : frame)
      if (pt.valid) {
        max_coord = std::max({max_coord, std::abs(pt.x), std::abs(pt.y), std::abs(pt.z)});
        max_residual = std::max(max_residual, pt.residual);
      }
  return static_cast<float>(std::max({max_coord / 32000.0, max_residual / 255.0, kMinScaleMm}));
}

// The 4th word of a float-format point is the integer-format word stored as a float: camera
// mask in bits 8-14, residual / scale in the low byte, -1 for an invalid point.
float residualWord(const C3dTrajectories::Point& pt, float scale) {
  if (!pt.valid) return -1.0f;
  long steps = 0;
  // A measured point keeps a non-zero byte: 0 would mark it as interpolated.
  if (pt.residual > 0) steps = std::clamp(std::lround(pt.residual / scale), 1L, 255L);
  return static_cast<float>((pt.camera_mask << 8) | steps);
}

std::vector<uint8_t> headerBlock(size_t points, size_t frames, float scale, uint16_t data_start,
                                 float rate) {
  ByteWriter h;
  h.u8(2);  // word 1: parameter section block, data format key
  h.u8(kDataFormatKey);
  h.u16(static_cast<uint16_t>(points));  // word 2
  h.u16(0);                              // word 3: analog values per frame
  h.u16(1);                              // word 4: first frame
  h.u16(static_cast<uint16_t>(std::min(frames, kFloatFrameCountFrom)));  // word 5: last frame
  h.u16(0);            // word 6: max interpolation gap; nothing here is interpolated
  h.f32(-scale);       // words 7-8
  h.u16(data_start);   // word 9
  h.u16(0);            // word 10: analog samples per frame
  h.f32(rate);         // words 11-12
  h.zerosTo(2 * 149);  // words 13-149 unused (no label/range section)
  h.u16(12345);        // word 150: key for 4-character event labels
  h.u16(0);            // word 151: no header events
  h.zerosTo(kBlockBytes);
  return std::move(h.bytes());
}

// Builds the parameter section; returns it and the data start block.
std::pair<std::vector<uint8_t>, uint16_t> parameterSection(const C3dTrajectories& d, float scale) {
  constexpr int kPoint = 1, kAnalog = 2;
  const size_t n_frames = d.frames.size();
  ParameterSectionWriter s;
  s.group(kPoint, "POINT", "3-D point trajectories");
  s.parameter(kPoint, "USED", true, int16Value(static_cast<uint16_t>(d.labels.size())),
              "Number of 3-D points per frame", "labels");
  s.parameter(kPoint, "FRAMES", true,
              n_frames < kFloatFrameCountFrom ? int16Value(static_cast<uint16_t>(n_frames))
                                              : floatValue(static_cast<float>(n_frames)),
              "Number of frames", "frames");
  const size_t data_start_at = s.parameter(kPoint, "DATA_START", true, int16Value(0),
                                           "Block where the 3-D data starts", "frames");
  s.parameter(kPoint, "SCALE", true, floatValue(-scale),
              "Negative: float data; magnitude: resolution and residual unit (mm)", "frames");
  s.parameter(kPoint, "RATE", true, floatValue(static_cast<float>(d.frame_rate_hz)),
              "Frames per second", "frame_rate_hz");
  s.parameter(kPoint, "UNITS", false, stringValue("mm"), "Units of the 3-D coordinates", "");
  // More than 255 strings continue in LABELS2, LABELS3...; all but the last hold 255.
  const std::vector<std::string> blank(d.labels.size());
  const std::vector<std::string>& descriptions = d.descriptions.empty() ? blank : d.descriptions;
  for (size_t begin = 0, k = 1; begin < d.labels.size(); begin += kMaxArrayDim, ++k) {
    const size_t end = std::min(begin + kMaxArrayDim, d.labels.size());
    const std::string suffix = k == 1 ? "" : std::to_string(k);
    s.parameter(kPoint, "LABELS" + suffix, false, stringsValue(d.labels, begin, end),
                "Point labels", "labels");
    s.parameter(kPoint, "DESCRIPTIONS" + suffix, false, stringsValue(descriptions, begin, end),
                "Point descriptions", "descriptions");
  }
  s.group(kAnalog, "ANALOG", "Analog channels (none recorded)");
  s.parameter(kAnalog, "USED", true, int16Value(0), "Number of analog channels", "");
  s.parameter(kAnalog, "RATE", true, floatValue(0), "Analog samples per second", "");
  if (s.blocks() > kMaxParameterBlocks)
    throw std::invalid_argument("labels: these labels and descriptions need " +
                                std::to_string(s.blocks()) + " parameter blocks, C3D allows 255");
  const auto data_start = static_cast<uint16_t>(2 + s.blocks());
  s.patchU16(data_start_at, data_start);
  return {s.finish(), data_start};
}

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

void writeFile(const fs::path& tmp, const fs::path& path, const std::vector<uint8_t>& header,
               const std::vector<uint8_t>& parameters, const C3dTrajectories& d, float scale) {
  const auto fail = [&] {
    throw std::runtime_error(path.string() + ": cannot write " + tmp.filename().string() + ": " +
                             std::strerror(errno));
  };
  std::unique_ptr<std::FILE, FileCloser> f(std::fopen(tmp.c_str(), "wb"));
  if (!f) fail();
  const auto put = [&](const uint8_t* p, size_t n) {
    if (n > 0 && std::fwrite(p, 1, n, f.get()) != n) fail();
  };
  put(header.data(), header.size());
  put(parameters.data(), parameters.size());
  std::vector<uint8_t> frame(d.labels.size() * kPointBytes);
  for (const auto& points : d.frames) {
    uint8_t* out = frame.data();
    for (const auto& pt : points) {
      // Invalid points get zeros, never whatever stale position the caller left there.
      putF32(out, pt.valid ? static_cast<float>(pt.x) : 0.0f);
      putF32(out + 4, pt.valid ? static_cast<float>(pt.y) : 0.0f);
      putF32(out + 8, pt.valid ? static_cast<float>(pt.z) : 0.0f);
      putF32(out + 12, residualWord(pt, scale));
      out += kPointBytes;
    }
    put(frame.data(), frame.size());
  }
  const size_t tail = d.frames.size() * frame.size() % kBlockBytes;
  const std::vector<uint8_t> zeros(tail == 0 ? 0 : kBlockBytes - tail, 0);
  put(zeros.data(), zeros.size());
  // fclose reports deferred write errors (a full disk shows up here).
  if (std::fclose(f.release()) != 0) fail();
}

// --- reading ---

struct Parameter {
  int8_t type = 0;
  std::vector<size_t> dims;
  std::vector<uint8_t> data;
};
using Parameters = std::map<std::string, Parameter>;  // "GROUP:NAME", upper case

std::string upper(std::string s) {
  for (char& c : s)
    c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::string trimmed(std::string_view s) {
  const size_t b = s.find_first_not_of(std::string_view(" \0", 2));
  if (b == std::string_view::npos) return {};
  return std::string(s.substr(b, s.find_last_not_of(std::string_view(" \0", 2)) - b + 1));
}

const char* processorName(int type) {
  switch (type) {
    case 85:
      return "DEC";
    case 86:
      return "SGI/MIPS";
    default:
      return "unknown";
  }
}

// Throws a bare message; readC3d adds the file name.
Parameters parseParameters(const std::vector<uint8_t>& s) {
  std::map<int, std::string> groups;
  std::vector<std::tuple<int, std::string, Parameter>> records;
  size_t pos = 4;
  while (pos + 2 <= s.size()) {
    const int name_len = std::abs(static_cast<int8_t>(s[pos]));
    const int id = static_cast<int8_t>(s[pos + 1]);
    if (name_len == 0 || id == 0) break;  // past the last record: zero padding
    const auto corrupt = [&](const std::string& what) {
      return std::runtime_error("parameter section corrupt at byte " + std::to_string(pos) + ": " +
                                what);
    };
    const size_t offset_at = pos + 2 + name_len;
    if (offset_at + 2 > s.size()) throw corrupt("record runs past the section");
    const std::string name =
        upper(std::string(reinterpret_cast<const char*>(&s[pos + 2]), name_len));
    const auto offset = static_cast<int16_t>(getU16(&s[offset_at]));
    const size_t end = offset == 0 ? s.size() : offset_at + offset;
    if (offset < 0 || (offset > 0 && offset < 2) || end > s.size())
      throw corrupt(name + " points to the next record outside the section");
    if (id < 0) {
      groups[-id] = name;
    } else {
      const uint8_t* body = &s[offset_at + 2];
      const size_t body_size = end - (offset_at + 2);
      if (body_size < 2) throw corrupt(name + " has no type");
      Parameter p;
      p.type = static_cast<int8_t>(body[0]);
      if (p.type != kChar && p.type != kByte && p.type != kInt16 && p.type != kFloat)
        throw corrupt(name + " has data type " + std::to_string(p.type));
      const size_t n_dims = body[1];
      if (2 + n_dims > body_size) throw corrupt(name + " dimensions run past the record");
      size_t count = 1;
      for (size_t i = 0; i < n_dims; ++i) {
        p.dims.push_back(body[2 + i]);
        count *= body[2 + i];
      }
      const size_t bytes = count * static_cast<size_t>(std::abs(p.type));
      if (2 + n_dims + bytes > body_size) throw corrupt(name + " data run past the record");
      p.data.assign(body + 2 + n_dims, body + 2 + n_dims + bytes);
      records.emplace_back(id, name, std::move(p));
    }
    if (offset == 0) break;
    pos = end;
  }
  // Records may come in any order, parameters before their group.
  Parameters out;
  for (auto& [id, name, p] : records)
    if (auto g = groups.find(id); g != groups.end()) out[g->second + ":" + name] = std::move(p);
  return out;
}

const Parameter* find(const Parameters& params, const std::string& key) {
  auto it = params.find(key);
  return it == params.end() ? nullptr : &it->second;
}

// First element as a number. 16-bit counts are read unsigned, as the guide extends them.
std::optional<double> number(const Parameter* p) {
  if (!p || p->data.empty()) return std::nullopt;
  switch (p->type) {
    case kByte:
      return p->data[0];
    case kInt16:
      if (p->data.size() < 2) return std::nullopt;
      return getU16(p->data.data());
    case kFloat:
      if (p->data.size() < 4) return std::nullopt;
      return getF32(p->data.data());
    default:
      return std::nullopt;
  }
}

std::vector<std::string> strings(const Parameter* p) {
  std::vector<std::string> out;
  if (!p || p->type != kChar) return out;
  const size_t width = p->dims.empty() ? 1 : p->dims[0];
  if (width == 0) return out;
  for (size_t at = 0; at + width <= p->data.size(); at += width)
    out.push_back(
        trimmed(std::string_view(reinterpret_cast<const char*>(p->data.data()) + at, width)));
  return out;
}

// LABELS, then LABELS2, LABELS3... as one list.
std::vector<std::string> stringList(const Parameters& params, const std::string& key) {
  std::vector<std::string> out = strings(find(params, key));
  for (int k = 2;; ++k) {
    const Parameter* more = find(params, key + std::to_string(k));
    if (!more) return out;
    const std::vector<std::string> part = strings(more);
    out.insert(out.end(), part.begin(), part.end());
  }
}

std::string str(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

void writeC3d(const fs::path& path, const C3dTrajectories& data) {
  validate(data);
  const float scale = pointScale(data);
  const auto [parameters, data_start] = parameterSection(data, scale);
  const std::vector<uint8_t> header =
      headerBlock(data.labels.size(), data.frames.size(), scale, data_start,
                  static_cast<float>(data.frame_rate_hz));
  fs::path tmp = path;
  tmp += ".partial";
  try {
    writeFile(tmp, path, header, parameters, data, scale);
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec)
      throw std::runtime_error(path.string() + ": cannot write (renaming " +
                               tmp.filename().string() + " into place failed: " + ec.message() +
                               ")");
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

C3dTrajectories readC3d(const fs::path& path) {
  const std::string file = path.string();
  const auto error = [&](const std::string& what) {
    return std::runtime_error(file + ": " + what);
  };
  std::ifstream in(path, std::ios::binary);
  if (!in) throw error("cannot open");
  const auto read = [&](uint8_t* p, size_t n) {
    return static_cast<bool>(in.read(reinterpret_cast<char*>(p), static_cast<std::streamsize>(n)));
  };
  std::array<uint8_t, kBlockBytes> header{};
  if (!read(header.data(), header.size())) throw error("too short for a C3D header (512 bytes)");
  if (header[1] != kDataFormatKey) {
    char key[8];
    std::snprintf(key, sizeof key, "0x%02x", header[1]);
    throw error(std::string("not a C3D file (byte 2 is ") + key + ", expected 0x50)");
  }
  const size_t parameter_block = header[0];
  if (parameter_block < 2)
    throw error("header points to parameter block " + std::to_string(parameter_block));

  std::vector<uint8_t> section(4);
  in.seekg(static_cast<std::streamoff>((parameter_block - 1) * kBlockBytes));
  if (!read(section.data(), 4)) throw error("truncated before the parameter section");
  if (section[3] != kIntelProcessor)
    throw error("processor type " + std::to_string(section[3]) + " (" + processorName(section[3]) +
                ") is not supported, only Intel (84)");
  if (section[2] == 0) throw error("parameter section has 0 blocks");
  section.resize(section[2] * kBlockBytes);
  if (!read(section.data() + 4, section.size() - 4))
    throw error("truncated in the parameter section");
  Parameters params;
  try {
    params = parseParameters(section);
  } catch (const std::runtime_error& e) {
    throw error(e.what());
  }

  // A count from a parameter of any type: a float one may hold anything (NaN, 1e30, -3), which
  // no cast to size_t survives. 16 bits at most, as the header's words hold them.
  const auto count = [&](const char* key, double v) {
    if (!(v >= 0 && v <= 65535) || v != std::floor(v))
      throw error(std::string(key) + " is " + str(v) + ", expected a whole number 0..65535");
    return static_cast<size_t>(v);
  };
  // The parameters are the master copy; the header only when one is missing.
  const size_t points =
      count("POINT:USED", number(find(params, "POINT:USED")).value_or(getU16(&header[2])));
  const double scale = number(find(params, "POINT:SCALE")).value_or(getF32(&header[12]));
  if (!(scale < 0))
    throw error("POINT:SCALE is " + str(scale) +
                ": integer 3-D data is not supported, only floating-point (negative SCALE)");
  const double rate = number(find(params, "POINT:RATE")).value_or(getF32(&header[20]));
  if (!(rate > 0) || !std::isfinite(rate))
    throw error("POINT:RATE is " + str(rate) + ", expected > 0");
  const size_t data_start = count(
      "POINT:DATA_START", number(find(params, "POINT:DATA_START")).value_or(getU16(&header[16])));
  if (data_start < 2) throw error("POINT:DATA_START is " + std::to_string(data_start));

  double frames = 0;
  if (const Parameter* p = find(params, "POINT:FRAMES")) {
    frames = number(p).value_or(0);
    // At the 16-bit limit the real count may be in C-Motion's LONG_FRAMES. (Vicon's TRIAL
    // field numbers are not read: files above 65535 frames that only have those are cut.)
    if (p->type == kInt16 && frames == 65535)
      frames = std::max(frames, number(find(params, "POINT:LONG_FRAMES")).value_or(0));
  } else {
    const int first = getU16(&header[6]), last = getU16(&header[8]);
    frames = last >= first ? last - first + 1 : 0;
  }
  if (!(frames >= 0) || frames > static_cast<double>(kMaxFrames))
    throw error("POINT:FRAMES is " + str(frames));

  size_t analog_values = 0;  // per frame, skipped
  if (const size_t channels = count("ANALOG:USED", number(find(params, "ANALOG:USED")).value_or(0));
      channels > 0) {
    const std::optional<double> analog_rate = number(find(params, "ANALOG:RATE"));
    const double per_frame = analog_rate && *analog_rate > 0
                                 ? std::round(*analog_rate / rate)
                                 : static_cast<double>(getU16(&header[18]));
    analog_values = channels * count("ANALOG:RATE / POINT:RATE", per_frame);
  }

  C3dTrajectories out;
  out.frame_rate_hz = rate;
  out.labels = stringList(params, "POINT:LABELS");
  if (out.labels.size() < points)
    throw error("POINT:LABELS has " + std::to_string(out.labels.size()) + " labels for " +
                std::to_string(points) + " points (POINT:USED)");
  out.labels.resize(points);
  out.descriptions = stringList(params, "POINT:DESCRIPTIONS");
  out.descriptions.resize(points);
  if (std::all_of(out.descriptions.begin(), out.descriptions.end(),
                  [](const std::string& s) { return s.empty(); }))
    out.descriptions.clear();

  const size_t n_frames = static_cast<size_t>(frames);
  const size_t stride = (points * 4 + analog_values) * 4;
  const auto start = static_cast<uintmax_t>(data_start - 1) * kBlockBytes;
  // Checked before allocating, so a corrupt count cannot ask for gigabytes.
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  const uintmax_t held = ec || size < start || stride == 0 ? 0 : (size - start) / stride;
  if (stride > 0 && held < n_frames)
    throw error("truncated: POINT:FRAMES is " + std::to_string(n_frames) + " but the file holds " +
                std::to_string(held) + " frames");
  in.seekg(static_cast<std::streamoff>(start));
  const auto abs_scale = std::abs(scale);
  // Without frames the stride was checked against nothing: no buffer for it.
  std::vector<uint8_t> buf(n_frames > 0 ? stride : 0);
  out.frames.resize(n_frames);
  for (size_t f = 0; f < n_frames; ++f) {
    if (!read(buf.data(), buf.size()))
      throw error("truncated in 3-D frame " + std::to_string(f + 1));
    out.frames[f].resize(points);
    for (size_t p = 0; p < points; ++p) {
      const uint8_t* in_pt = &buf[p * kPointBytes];
      const float x = getF32(in_pt), y = getF32(in_pt + 4), z = getF32(in_pt + 8);
      const float word = getF32(in_pt + 12);
      C3dTrajectories::Point& pt = out.frames[f][p];
      // Negative (as a signed 16-bit word) means invalid; so does a position that is no number.
      if (!(word >= 0 && word < 32768) || !std::isfinite(x) || !std::isfinite(y) ||
          !std::isfinite(z)) {
        pt.residual = -1;
        continue;
      }
      const int bits = static_cast<int>(word);
      pt = {x, y, z, (bits & 0xff) * abs_scale, true, (bits >> 8) & 0x7f};
    }
  }
  return out;
}

}  // namespace handscan
