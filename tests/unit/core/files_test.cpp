#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "processing/core/mesh.h"
#include "processing/core/npy.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

fs::path temp(const std::string& name) {
  return fs::temp_directory_path() / ("handscan_files_" + std::to_string(::getpid()) + name);
}

TEST(Npy, RoundTripAndNumpyHeader) {
  FloatImage img{3, 5, {}};
  for (int i = 0; i < 15; ++i)
    img.data.push_back(i * 0.25f);
  img.data[7] = std::numeric_limits<float>::quiet_NaN();
  const fs::path p = temp("a.npy");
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
  const fs::path p = temp("t.ply");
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
  const fs::path p = temp("bad.ply");
  std::ofstream(p) << "ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 0\nend_header\n";
  EXPECT_THROW(readPly(p), std::runtime_error);
  fs::remove(p);
}

}  // namespace
}  // namespace handscan
