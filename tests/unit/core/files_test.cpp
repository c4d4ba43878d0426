#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "core/mesh.h"
#include "core/npy.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

TEST(Npy, RoundTripAndNumpyHeader) {
  FloatImage img{3, 5, {}};
  for (int i = 0; i < 15; ++i)
    img.data.push_back(i * 0.25f);
  img.data[7] = std::numeric_limits<float>::quiet_NaN();
  const testing::TempDir tmp("handscan_files");
  const fs::path p = tmp / "a.npy";
  writeNpy(p, img);
  std::ifstream f(p, std::ios::binary);
  std::string head(128, '\0');
  f.read(head.data(), 128);
  EXPECT_EQ(head.substr(1, 5), "NUMPY");
  EXPECT_NE(head.find("'shape': (3, 5)"), std::string::npos);
  // numpy requires the data to start on a 64-byte boundary.
  const size_t header_len =
      static_cast<unsigned char>(head[8]) | (static_cast<unsigned char>(head[9]) << 8);
  EXPECT_EQ((10 + header_len) % 64, 0u);
  const FloatImage back = readNpy(p);
  fs::remove(p);
  EXPECT_EQ(back.rows, 3);
  EXPECT_EQ(back.cols, 5);
  EXPECT_FLOAT_EQ(back.at(2, 4), 14 * 0.25f);
  EXPECT_TRUE(std::isnan(back.at(1, 2)));
}

TEST(Ply, RoundTripOfAClosedTetrahedron) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  EXPECT_EQ(countBoundaryOrNonManifoldEdges(m), 0u);
  const testing::TempDir tmp("handscan_files");
  const fs::path p = tmp / "t.ply";
  writePly(p, m, {{"deform_mm", {0.f, 1.f, 2.f, 3.f}}}, {{"segment", {1, 2, 3, 4}}});
  const TriangleMesh back = readPly(p);
  fs::remove(p);
  ASSERT_EQ(back.vertices.size(), 4u);
  ASSERT_EQ(back.triangles.size(), 4u);
  EXPECT_EQ(back.vertices[3], m.vertices[3]);
  EXPECT_EQ(back.triangles[3], m.triangles[3]);
  m.triangles.pop_back();
  EXPECT_EQ(countBoundaryOrNonManifoldEdges(m), 3u);
}

TEST(Ply, RejectsTruncatedFile) {
  const testing::TempDir tmp("handscan_files");
  const fs::path p = tmp / "bad.ply";
  std::ofstream(p) << "ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 0\nend_header\n";
  EXPECT_THROW(readPly(p), std::runtime_error);
  fs::remove(p);
}

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// Header counts are checked against the file before anything is allocated for them: the message
// names the file and the count, never "std::bad_alloc", "stoi" or "vector::_M_default_append".
TEST(Npy, AHugeOrOversizedShapeIsAnErrorNamingTheFileNotAnAllocation) {
  const testing::TempDir tmp("handscan_files");
  const fs::path p = tmp / "huge.npy";
  auto write = [&](const std::string& shape) {
    std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': " + shape + ", }";
    header.append((64 - (10 + header.size() + 1) % 64) % 64, ' ');
    header.push_back('\n');
    std::ofstream f(p, std::ios::binary);
    f.write("\x93NUMPY\x01\x00", 8);
    f.put(static_cast<char>(header.size() & 0xff)).put(static_cast<char>(header.size() >> 8));
    f << header << std::string(16, '\0');
  };
  write("(100000, 100000)");
  EXPECT_THAT(errorOf([&] { readNpy(p); }),
              ::testing::HasSubstr("shape (100000, 100000) needs 40000000000 bytes of data, the "
                                   "file has 16"));
  write("(99999999999999999999, 2)");
  EXPECT_THAT(errorOf([&] { readNpy(p); }),
              ::testing::HasSubstr("shape: rows 99999999999999999999"));
  EXPECT_THAT(errorOf([&] { readNpy(p); }), ::testing::HasSubstr(p.string()));
  fs::remove(p);
}

TEST(Ply, HugeOrNegativeCountsAreErrorsNamingTheFileNotAllocations) {
  const testing::TempDir tmp("handscan_files");
  const fs::path p = tmp / "counts.ply";
  auto write = [&](const std::string& vertices, const std::string& format) {
    std::ofstream(p) << "ply\nformat " << format << " 1.0\nelement vertex " << vertices
                     << "\nproperty float x\nproperty float y\nproperty float z\n"
                        "element face 0\nend_header\n0 0 0\n";
  };
  write("-5", "ascii");
  EXPECT_THAT(errorOf([&] { readPly(p); }),
              ::testing::HasSubstr("element vertex: expected a count (got '-5')"));
  write("400000000000", "binary_little_endian");
  EXPECT_THAT(errorOf([&] { readPly(p); }),
              ::testing::HasSubstr("400000000000 vertices and 0 faces do not fit"));
  write("99999999999999999999999", "ascii");
  EXPECT_THAT(errorOf([&] { readPly(p); }), ::testing::HasSubstr("expected a count"));
  write("3", "ascii");
  EXPECT_THAT(errorOf([&] { readPly(p); }), ::testing::HasSubstr("do not fit"));
  fs::remove(p);
}

}  // namespace
}  // namespace handscan
