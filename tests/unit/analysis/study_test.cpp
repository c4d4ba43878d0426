// Reading a processed folder: what it gives, and bad input named by file, line and column.
#include "processing/analysis/study.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class ProcessedFolder : public ::testing::Test {
 protected:
  testing::TempDir tmp{"study_test"};
  const fs::path& dir = tmp.path();

  void SetUp() override {
    fs::create_directories(dir / "range" / "set_000000");
    fs::create_directories(dir / "range" / "set_000007");
    RigCalibration rig;
    CameraCalibration c;
    c.name = "cam_00";
    c.role = CameraRole::kScanner;
    c.width = 4;
    c.height = 3;
    c.K << 100, 0, 1.5, 0, 100, 1, 0, 0, 1;
    c.t = {0, 0, 500};
    rig.cameras.push_back(c);
    rig.projector = c;
    saveRig(rig, dir / "rig.yaml");
    SegmentSpec a{"A", -1, {}, false, {}}, b{"B", 0, {}, false, {}};
    for (int i = 0; i < 3; ++i) {
      a.markers.push_back({"a" + std::to_string(i), Eigen::Vector3d(i, i * i, 1)});
      b.markers.push_back({"b" + std::to_string(i), Eigen::Vector3d(10 + i, i, 2)});
    }
    HandModel({a, b}).save(dir / "hand.yaml");
    write("segments.csv",
          "seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n"
          "0,A,1,0,0,0,1,2,3,0.01,1\n0,B,,,,,,,,,0\n7,A,1,0,0,0,4,5,6,0.01,1\n"
          "7,B,0.7071067811865476,0.7071067811865476,0,0,0,0,0,0.01,1\n");
    write("markers.csv",
          "seq,segment,marker,x,y,z,residual_px,n_views\n0,A,a1,1,2,3,0.1,4\n"
          "0,B,b2,,,,,0\n0,-,-,9,9,9,0.2,2\n");
    FloatImage d;
    d.rows = 3;
    d.cols = 4;
    d.data.assign(12, 400.f);
    writeNpy(dir / "range" / "set_000000" / "cam_00.npy", d);
    writeNpy(dir / "range" / "set_000007" / "cam_00.npy", d);
  }
  void write(const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
  }
  std::string error() {
    try {
      const Study s = openProcessedStudy(dir);
      s.load_views(0);
      s.load_views(1);
    } catch (const StudyError& e) {
      return e.what();
    }
    return "";
  }
};

TEST_F(ProcessedFolder, GivesThePosesMotionsMarkersAndViews) {
  const Study s = openProcessedStudy(dir);
  ASSERT_EQ(s.poses.size(), 2u);
  EXPECT_EQ(s.poses[1].seq, 7);
  ASSERT_TRUE(s.poses[0].world_from_segment[0]);
  EXPECT_EQ(s.poses[0].world_from_segment[0]->translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(s.poses[0].world_from_segment[1]) << "valid 0: no motion, never a stale one";
  EXPECT_NEAR(s.poses[1].world_from_segment[1]->linear()(2, 1), 1.0, 1e-12);  // 90° about x
  EXPECT_EQ(s.poses[0].markers[0][1], Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(std::isnan(s.poses[0].markers[0][0].x())) << "not in markers.csv: NaN";
  EXPECT_TRUE(std::isnan(s.poses[0].markers[1][2].x())) << "not reconstructed: NaN";
  const auto views = s.load_views(1);
  ASSERT_EQ(views.size(), 1u);
  EXPECT_EQ(views[0].depth.at(2, 3), 400.f);
}

TEST_F(ProcessedFolder, ABadCellIsNamedByFileLineAndColumn) {
  write("segments.csv", "seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n0,A,1,0,0,0,1,x2,3,0,1\n");
  EXPECT_THAT(error(), HasSubstr("segments.csv: line 2: ty: expected a number (got 'x2')"));
}

TEST_F(ProcessedFolder, AnUnknownSegmentOrMarkerIsNamed) {
  write("markers.csv", "seq,segment,marker,x,y,z,residual_px,n_views\n0,A,zz,1,2,3,0,2\n");
  EXPECT_THAT(error(), HasSubstr("markers.csv: line 2: marker: unknown marker 'zz'"));
  write("markers.csv", "seq,segment,marker,x,y,z,residual_px,n_views\n0,Q,a1,1,2,3,0,2\n");
  EXPECT_THAT(error(), HasSubstr("markers.csv: line 2: segment: unknown segment 'Q'"));
}

TEST_F(ProcessedFolder, ANonUnitQuaternionIsRefused) {
  write("segments.csv", "seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n0,A,2,0,0,0,1,2,3,0,1\n");
  EXPECT_THAT(error(), HasSubstr("line 2: qw: quaternion norm 2"));
}

TEST_F(ProcessedFolder, AMissingFileOrColumnOrARangeImageOfTheWrongSizeIsNamed) {
  fs::remove(dir / "markers.csv");
  EXPECT_THAT(error(), HasSubstr("markers.csv: missing (is this a folder written by"));
  write("markers.csv", "seq,segment,marker,x,y\n");
  EXPECT_THAT(error(), HasSubstr("markers.csv: header: no column 'z'"));
  write("markers.csv", "seq,segment,marker,x,y,z\n");
  FloatImage d;
  d.rows = 2;
  d.cols = 2;
  d.data.assign(4, 1.f);
  writeNpy(dir / "range" / "set_000007" / "cam_00.npy", d);
  EXPECT_THAT(error(), HasSubstr("set_000007/cam_00.npy: 2×2 (the camera is 4×3)"));
}

}  // namespace
}  // namespace handscan
