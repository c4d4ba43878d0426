#include "processing/markers/c3d.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using Point = C3dTrajectories::Point;

constexpr double kPositionTolMm = 1e-4;  // float32 of coordinates below 1 m
constexpr double kResidualTolMm = 0.01;  // half a residual step (|POINT:SCALE|) here

fs::path partialOf(const fs::path& p) {
  return fs::path(p.string() + ".partial");
}

std::vector<uint8_t> slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}
void spit(const fs::path& p, const std::vector<uint8_t>& bytes) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// 3 markers x 5 frames at 120 Hz; marker 1 is missing in frame 2 with a stale position left in.
C3dTrajectories sample() {
  C3dTrajectories d;
  d.labels = {"index_3_m1", "thumb_tip", "wrist"};
  d.descriptions = {"index distal, marker 1", "", "wrist dorsal"};
  d.frame_rate_hz = 120;
  for (int f = 0; f < 5; ++f) {
    std::vector<Point> frame;
    for (int p = 0; p < 3; ++p)
      frame.push_back({10.0 * f + p + 0.123, -200.5 + f, 300.25 - 0.5 * p, 0.2 + 0.1 * p, true,
                       p == 2 ? 0 : 0b101});
    d.frames.push_back(frame);
  }
  d.frames[2][1] = {999, 999, 999, 0.3, false, 3};
  return d;
}

// --- a reader written from the guide's tables, independent of readC3d ---

uint16_t u16(const std::vector<uint8_t>& b, size_t at) {
  return static_cast<uint16_t>(b.at(at) | (b.at(at + 1) << 8));
}
float f32(const std::vector<uint8_t>& b, size_t at) {
  return std::bit_cast<float>(static_cast<uint32_t>(u16(b, at)) |
                              (static_cast<uint32_t>(u16(b, at + 2)) << 16));
}
uint16_t headerWord(const std::vector<uint8_t>& b, int word) {
  return u16(b, 2 * (word - 1));
}
float headerFloat(const std::vector<uint8_t>& b, int word) {
  return f32(b, 2 * (word - 1));
}

struct RawParameter {
  int type = 0;
  std::vector<int> dims;
  size_t data_at = 0;  // byte in the file
  bool locked = false;
};
struct RawParameters {
  std::map<std::string, RawParameter> by_name;  // "GROUP:NAME"
  bool ended_by_zero_offset = false;
};

RawParameters walkParameters(const std::vector<uint8_t>& b) {
  const size_t section = (b.at(0) - 1) * 512u;
  const size_t end = section + b.at(section + 2) * 512u;
  std::map<int, std::string> groups;
  std::vector<std::pair<int, std::pair<std::string, RawParameter>>> params;
  RawParameters out;
  for (size_t pos = section + 4; pos < end;) {
    const int len = std::abs(static_cast<int8_t>(b.at(pos)));
    const int id = static_cast<int8_t>(b.at(pos + 1));
    const std::string name(b.begin() + static_cast<long>(pos) + 2,
                           b.begin() + static_cast<long>(pos) + 2 + len);
    const size_t offset_at = pos + 2 + len;
    const int offset = static_cast<int16_t>(u16(b, offset_at));
    if (id < 0) {
      groups[-id] = name;
    } else {
      RawParameter p;
      p.locked = static_cast<int8_t>(b.at(pos)) < 0;
      p.type = static_cast<int8_t>(b.at(offset_at + 2));
      const int n_dims = b.at(offset_at + 3);
      for (int i = 0; i < n_dims; ++i)
        p.dims.push_back(b.at(offset_at + 4 + i));
      p.data_at = offset_at + 4 + n_dims;
      params.push_back({id, {name, p}});
    }
    if (offset == 0) {
      out.ended_by_zero_offset = true;
      break;
    }
    pos = offset_at + offset;
  }
  for (const auto& [id, named] : params)
    out.by_name[groups.at(id) + ":" + named.first] = named.second;
  return out;
}

std::string rawString(const std::vector<uint8_t>& b, const RawParameter& p, size_t index = 0) {
  const size_t width = p.dims.at(0);
  return std::string(b.begin() + static_cast<long>(p.data_at + index * width),
                     b.begin() + static_cast<long>(p.data_at + (index + 1) * width));
}

// `d` written to the C3D file `name` in a temporary folder and read back; the file's bytes into
// *bytes when given.
C3dTrajectories roundTrip(const C3dTrajectories& d, const std::string& name,
                          std::vector<uint8_t>* bytes = nullptr) {
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / name;
  writeC3d(p, d);
  if (bytes) *bytes = slurp(p);
  return readC3d(p);
}

// --- tests ---

TEST(C3d, RoundTripKeepsLabelsRatePositionsAndMissingPoints) {
  const C3dTrajectories d = sample();
  const C3dTrajectories back = roundTrip(d, "roundtrip.c3d");

  EXPECT_EQ(back.labels, d.labels);
  EXPECT_EQ(back.descriptions, d.descriptions);
  EXPECT_DOUBLE_EQ(back.frame_rate_hz, 120.0);
  ASSERT_EQ(back.frames.size(), 5u);
  for (size_t f = 0; f < 5; ++f) {
    ASSERT_EQ(back.frames[f].size(), 3u);
    for (size_t i = 0; i < 3; ++i) {
      const Point& want = d.frames[f][i];
      const Point& got = back.frames[f][i];
      ASSERT_EQ(got.valid, want.valid) << "frame " << f << " point " << i;
      if (!want.valid) {
        // Never the stale 999 mm the caller left in the struct.
        EXPECT_EQ(got.x, 0.0);
        EXPECT_EQ(got.y, 0.0);
        EXPECT_EQ(got.z, 0.0);
        EXPECT_LT(got.residual, 0.0);
        continue;
      }
      EXPECT_NEAR(got.x, want.x, kPositionTolMm);
      EXPECT_NEAR(got.y, want.y, kPositionTolMm);
      EXPECT_NEAR(got.z, want.z, kPositionTolMm);
      EXPECT_NEAR(got.residual, want.residual, kResidualTolMm);
      EXPECT_EQ(got.camera_mask, want.camera_mask);
    }
  }
}

TEST(C3d, FileLayoutFollowsTheGuide) {
  const C3dTrajectories d = sample();
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / "layout.c3d";
  writeC3d(p, d);
  const std::vector<uint8_t> b = slurp(p);
  fs::remove(p);
  ASSERT_GE(b.size(), 3 * 512u);
  EXPECT_EQ(b.size() % 512, 0u) << "sections are padded to 512-byte blocks";

  // Header (block 1).
  EXPECT_EQ(b[0], 2) << "parameter section block";
  EXPECT_EQ(b[1], 0x50);
  EXPECT_EQ(headerWord(b, 2), 3) << "points";
  EXPECT_EQ(headerWord(b, 3), 0) << "analog values per frame";
  EXPECT_EQ(headerWord(b, 4), 1) << "first frame";
  EXPECT_EQ(headerWord(b, 5), 5) << "last frame";
  const float scale = headerFloat(b, 7);
  EXPECT_LT(scale, 0.0f) << "negative scale: float data";
  EXPECT_EQ(headerWord(b, 10), 0) << "analog samples per frame";
  EXPECT_EQ(headerFloat(b, 11), 120.0f);

  // Parameter section header.
  const size_t section = 512;
  EXPECT_EQ(b[section + 3], 84) << "Intel processor";
  const int blocks = b[section + 2];
  ASSERT_GE(blocks, 1);

  const RawParameters params = walkParameters(b);
  EXPECT_TRUE(params.ended_by_zero_offset) << "the last record's offset to next must be 0";
  const auto& by = params.by_name;
  for (const char* name :
       {"POINT:USED", "POINT:FRAMES", "POINT:SCALE", "POINT:RATE", "POINT:DATA_START",
        "POINT:UNITS", "POINT:LABELS", "POINT:DESCRIPTIONS", "ANALOG:USED"})
    ASSERT_TRUE(by.count(name)) << name;

  EXPECT_EQ(by.at("POINT:USED").type, 2);
  EXPECT_EQ(u16(b, by.at("POINT:USED").data_at), 3);
  EXPECT_EQ(by.at("POINT:FRAMES").type, 2);
  EXPECT_EQ(u16(b, by.at("POINT:FRAMES").data_at), 5);
  EXPECT_EQ(by.at("POINT:SCALE").type, 4);
  EXPECT_EQ(f32(b, by.at("POINT:SCALE").data_at), scale) << "header copy matches parameter";
  EXPECT_EQ(by.at("POINT:RATE").type, 4);
  EXPECT_EQ(f32(b, by.at("POINT:RATE").data_at), 120.0f);
  EXPECT_TRUE(by.at("POINT:RATE").locked);
  const RawParameter& units = by.at("POINT:UNITS");
  EXPECT_EQ(units.type, -1);
  EXPECT_EQ(units.dims, std::vector<int>{2});
  EXPECT_EQ(rawString(b, units), "mm");
  const RawParameter& labels = by.at("POINT:LABELS");
  EXPECT_EQ(labels.type, -1);
  ASSERT_EQ(labels.dims, (std::vector<int>{10, 3})) << "[longest label, count]";
  EXPECT_EQ(rawString(b, labels, 0), "index_3_m1");
  EXPECT_EQ(rawString(b, labels, 1), "thumb_tip ") << "padded with spaces";
  EXPECT_EQ(rawString(b, labels, 2), "wrist     ");
  EXPECT_EQ(u16(b, by.at("ANALOG:USED").data_at), 0);

  const int data_start = u16(b, by.at("POINT:DATA_START").data_at);
  EXPECT_EQ(data_start, headerWord(b, 9));
  EXPECT_EQ(data_start, 2 + blocks) << "data follow the parameter section";

  // First frame: x, y, z, residual word per point.
  const size_t data = (data_start - 1) * 512u;
  for (size_t i = 0; i < 3; ++i) {
    const Point& want = d.frames[0][i];
    EXPECT_EQ(f32(b, data + 16 * i), static_cast<float>(want.x));
    EXPECT_EQ(f32(b, data + 16 * i + 4), static_cast<float>(want.y));
    EXPECT_EQ(f32(b, data + 16 * i + 8), static_cast<float>(want.z));
    const float word = f32(b, data + 16 * i + 12);
    ASSERT_EQ(word, std::floor(word)) << "the residual word is an integer stored as float";
    const int bits = static_cast<int>(word);
    EXPECT_EQ(bits >> 8, want.camera_mask);
    EXPECT_NEAR((bits & 0xff) * -scale, want.residual, kResidualTolMm);
  }
  // Frame 2, point 1 is missing: zeros and -1.
  const size_t missing = data + 2 * 3 * 16 + 16;
  EXPECT_EQ(f32(b, missing), 0.0f);
  EXPECT_EQ(f32(b, missing + 4), 0.0f);
  EXPECT_EQ(f32(b, missing + 8), 0.0f);
  EXPECT_EQ(f32(b, missing + 12), -1.0f);
}

void expectRejected(const C3dTrajectories& d, const std::string& field) {
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / "bad.c3d";
  try {
    writeC3d(p, d);
    ADD_FAILURE() << "accepted bad " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(p));
  EXPECT_FALSE(fs::exists(partialOf(p)));
}

TEST(C3d, BadInputNamesTheField) {
  C3dTrajectories d = sample();
  d.frame_rate_hz = 0;
  expectRejected(d, "frame_rate_hz");
  d.frame_rate_hz = std::nan("");
  expectRejected(d, "frame_rate_hz");

  d = sample();
  d.frames[3].pop_back();
  expectRejected(d, "frames[3]");

  d = sample();
  d.labels.pop_back();  // 2 labels for 3 points per frame
  d.descriptions.clear();
  expectRejected(d, "frames[0]");

  d = sample();
  d.descriptions.pop_back();
  expectRejected(d, "descriptions");

  d = sample();
  d.labels[2] = "thumb_tip";
  expectRejected(d, "labels[2]");
  d.labels[2] = "";
  expectRejected(d, "labels[2]");
  d.labels[2] = "wrist ";
  expectRejected(d, "labels[2]");
  d.labels[2] = std::string(256, 'w');
  expectRejected(d, "labels[2]");

  d = sample();
  d.frames[1][0].camera_mask = 0x80;
  expectRejected(d, "frames[1][0].camera_mask");
  d = sample();
  d.frames[1][2].residual = -1;  // a valid point with an invalid residual
  expectRejected(d, "frames[1][2].residual");
  d = sample();
  d.frames[4][1].z = INFINITY;
  expectRejected(d, "frames[4][1]");

  d = sample();
  d.frames.clear();
  expectRejected(d, "frames");
}

TEST(C3d, PartialFileNeverRemains) {
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / "partial.c3d";
  writeC3d(p, sample());
  EXPECT_TRUE(fs::exists(p));
  EXPECT_FALSE(fs::exists(partialOf(p)));

  // A rejected write leaves the existing file as it was.
  const std::vector<uint8_t> before = slurp(p);
  C3dTrajectories bad = sample();
  bad.frame_rate_hz = -1;
  EXPECT_THROW(writeC3d(p, bad), std::invalid_argument);
  EXPECT_EQ(slurp(p), before);
  EXPECT_FALSE(fs::exists(partialOf(p)));
  fs::remove(p);

  // The target is a directory: the data are written, the rename fails.
  const fs::path dir = tmp / "is_a_dir.c3d";
  fs::create_directories(dir / "child");
  try {
    writeC3d(dir, sample());
    ADD_FAILURE() << "wrote over a directory";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(dir.string()), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(partialOf(dir)));
  EXPECT_TRUE(fs::is_directory(dir / "child"));
  fs::remove_all(dir);

  // The folder does not exist: the .partial cannot even be created.
  const fs::path nowhere = tmp / "missing_dir" / "out.c3d";
  try {
    writeC3d(nowhere, sample());
    ADD_FAILURE() << "wrote into a missing folder";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(nowhere.string()), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(nowhere));
  EXPECT_FALSE(fs::exists(partialOf(nowhere)));
}

TEST(C3d, MoreThan255PointsContinueInLabels2) {
  C3dTrajectories d;
  d.frame_rate_hz = 100;
  for (int i = 0; i < 300; ++i)
    d.labels.push_back(std::string("m").append(std::to_string(i)));
  std::vector<Point> frame(300);
  for (int i = 0; i < 300; ++i)
    frame[i] = {1.0 * i, 2.0, 3.0, 0.5, true, 1};
  d.frames = {frame, frame};
  std::vector<uint8_t> b;
  const C3dTrajectories back = roundTrip(d, "labels2.c3d", &b);

  const RawParameters params = walkParameters(b);
  EXPECT_EQ(params.by_name.at("POINT:LABELS").dims, (std::vector<int>{4, 255}));
  EXPECT_EQ(params.by_name.at("POINT:LABELS2").dims, (std::vector<int>{4, 45}));
  EXPECT_EQ(params.by_name.at("POINT:DESCRIPTIONS2").dims, (std::vector<int>{1, 45}));
  EXPECT_EQ(u16(b, params.by_name.at("POINT:USED").data_at), 300);
  EXPECT_EQ(back.labels, d.labels);
  EXPECT_TRUE(back.descriptions.empty());
  ASSERT_EQ(back.frames.size(), 2u);
  EXPECT_NEAR(back.frames[1][299].x, 299.0, kPositionTolMm);
}

TEST(C3d, LongRecordingStoresFrameCountAsFloat) {
  // 65535 and more frames do not fit the 16-bit count; the guide says to store it as float.
  constexpr size_t kFrames = 70000;
  C3dTrajectories d;
  d.labels = {"wrist"};
  d.frame_rate_hz = 200;
  d.frames.resize(kFrames, std::vector<Point>(1));
  for (size_t f = 0; f < kFrames; ++f)
    d.frames[f][0] = {0.01 * f, 0, 0, 0.1, f % 1000 != 0, 0};
  std::vector<uint8_t> b;
  const C3dTrajectories back = roundTrip(d, "long.c3d", &b);

  const RawParameters params = walkParameters(b);
  const RawParameter& frames = params.by_name.at("POINT:FRAMES");
  EXPECT_EQ(frames.type, 4);
  EXPECT_EQ(f32(b, frames.data_at), 70000.0f);
  EXPECT_EQ(headerWord(b, 5), 65535) << "header last frame saturates";
  ASSERT_EQ(back.frames.size(), kFrames);
  EXPECT_NEAR(back.frames[kFrames - 1][0].x, 0.01 * (kFrames - 1), kPositionTolMm);
  EXPECT_FALSE(back.frames[69000][0].valid);
  EXPECT_TRUE(back.frames[69001][0].valid);
}

TEST(C3d, ZeroResidualMeansInterpolatedAndTinyResidualStaysMeasured) {
  C3dTrajectories d = sample();
  d.frames[0][0].residual = 0;     // interpolated or filtered in C3D terms
  d.frames[0][1].residual = 1e-6;  // far below one step, but measured
  const C3dTrajectories back = roundTrip(d, "residual.c3d");
  EXPECT_TRUE(back.frames[0][0].valid);
  EXPECT_EQ(back.frames[0][0].residual, 0.0);
  EXPECT_TRUE(back.frames[0][1].valid);
  EXPECT_GT(back.frames[0][1].residual, 0.0);
}

TEST(C3d, ReaderSkipsAnalogSamplesBetweenFrames) {
  // Other writers interleave analog samples after each frame's points; mimic one with two
  // channels at twice the point rate (4 floats per frame).
  const C3dTrajectories d = sample();
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / "analog.c3d";
  writeC3d(p, d);
  std::vector<uint8_t> b = slurp(p);
  const RawParameters params = walkParameters(b);
  const size_t used_at = params.by_name.at("ANALOG:USED").data_at;
  const size_t rate_at = params.by_name.at("ANALOG:RATE").data_at;
  b[used_at] = 2;
  const uint32_t rate_bits = std::bit_cast<uint32_t>(240.0f);
  for (int i = 0; i < 4; ++i)
    b[rate_at + i] = static_cast<uint8_t>(rate_bits >> (8 * i));
  const size_t data = (headerWord(b, 9) - 1) * 512u;
  std::vector<uint8_t> points(b.begin() + static_cast<long>(data), b.end());
  b.resize(data);
  for (size_t f = 0; f < 5; ++f) {
    b.insert(b.end(), points.begin() + static_cast<long>(f * 48),
             points.begin() + static_cast<long>((f + 1) * 48));
    b.insert(b.end(), 16, 0x7f);  // analog values that would be garbage as points
  }
  spit(p, b);
  const C3dTrajectories back = readC3d(p);
  fs::remove(p);
  ASSERT_EQ(back.frames.size(), 5u);
  EXPECT_NEAR(back.frames[4][2].x, d.frames[4][2].x, kPositionTolMm);
  EXPECT_NEAR(back.frames[4][2].z, d.frames[4][2].z, kPositionTolMm);
  EXPECT_FALSE(back.frames[2][1].valid);
}

void expectReadError(const fs::path& p, const std::string& what) {
  try {
    readC3d(p);
    ADD_FAILURE() << "read " << p << " without error";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(p.string()), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  }
}

TEST(C3d, ReadErrorsNameTheFileAndTheProblem) {
  const testing::TempDir tmp("handscan_c3d");
  const fs::path p = tmp / "broken.c3d";
  expectReadError(p, "cannot open");

  writeC3d(p, sample());
  const std::vector<uint8_t> good = slurp(p);

  std::vector<uint8_t> b = good;
  b[1] = 0x00;
  spit(p, b);
  expectReadError(p, "not a C3D file");

  b = good;
  b[512 + 3] = 85;
  spit(p, b);
  expectReadError(p, "processor type 85 (DEC)");

  b = good;
  b.resize((headerWord(good, 9) - 1) * 512u + 100);  // data cut in frame 3
  spit(p, b);
  expectReadError(p, "truncated");

  b = good;
  b.resize(300);
  spit(p, b);
  expectReadError(p, "too short");
  fs::remove(p);
}

}  // namespace
}  // namespace handscan
