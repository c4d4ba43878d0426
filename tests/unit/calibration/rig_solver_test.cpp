// The rig calibration's solver on corners projected with OpenCV's projectPoints from the
// simulated rig's true calibration, plus 0.1 px of noise: what it recovers, and how it reports
// the cameras it cannot calibrate.
#include "processing/calibration/rig_solver.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "processing/calibration/record.h"
#include "processing/calibration/rig_compare.h"
#include "simulator/calibration_clip.h"
#include "simulator/rig_layout.h"
#include "tests/support/opencv_projection.h"
#include "tests/support/temp_dir.h"

namespace handscan::calib {
namespace {
using ::testing::HasSubstr;

// Per axis; the rendered clips' detections scatter by about 0.055 px (charuco_test).
constexpr double kNoisePx = 0.07;

struct Scene {
  RigCalibration rig;
  CalibrationObservations obs;
};

// Corners of board pose k seen by camera c: the printed side towards it, every corner in the
// image, as OpenCV projects them.
BoardDetection observe(const CameraCalibration& cam, const CharucoBoard& board,
                       const Eigen::Isometry3d& T, std::mt19937_64& rng) {
  BoardDetection d;
  const Eigen::Vector3d normal_towards = -(T.linear().col(2));
  const Eigen::Vector3d to_camera = (cam.center() - T.translation()).normalized();
  if (normal_towards.dot(to_camera) < std::cos(70 * M_PI / 180)) return d;
  std::vector<Eigen::Vector3d> world;
  for (const auto& c : board.corners())
    world.push_back(T * c);
  const std::vector<cv::Point2f> px = testing::projectWithOpenCv(cam, world);
  std::normal_distribution<double> noise(0, kNoisePx);
  for (size_t i = 0; i < px.size(); ++i) {
    if (px[i].x < 2 || px[i].y < 2 || px[i].x > cam.width - 3 || px[i].y > cam.height - 3) continue;
    d.ids.push_back(static_cast<int>(i));
    // y drawn first, as g++ evaluated the two arguments when the thresholds were set (the
    // order is unspecified; clang's is the other).
    const double ny = noise(rng), nx = noise(rng);
    d.pixels.emplace_back(px[i].x + nx, px[i].y + ny);
  }
  if (d.ids.size() < 8) d = {};
  return d;
}

Scene makeScene(int cameras, int poses) {
  Scene s;
  sim::RigOptions ro;
  ro.cameras = cameras;
  s.rig = sim::makeRig(ro);
  s.obs.board = BoardSpec{};
  const CharucoBoard board(s.obs.board);
  std::mt19937_64 rng(11);
  s.obs.table_origin_mm = sim::tableBoardPose(s.obs.board).translation();
  for (const auto& c : s.rig.cameras)
    s.obs.cameras.push_back({c.name, c.role, c.width, c.height});
  for (int k = 0; k < poses; ++k) {
    const Eigen::Isometry3d T = sim::calibrationBoardPose(s.rig, s.obs.board, k, 5);
    std::vector<BoardDetection> row;
    for (const auto& c : s.rig.cameras)
      row.push_back(observe(c, board, T, rng));
    s.obs.detections.push_back(row);
  }
  return s;
}

CalibrationOptions quiet() {
  CalibrationOptions o;
  o.threads = 2;
  return o;
}

TEST(RigSolver, RecoversTheRigFromOpenCvProjections) {
  const Scene s = makeScene(39, 80);
  const CalibrationResult r = calibrateRig(s.obs, quiet());
  ASSERT_TRUE(r.complete());
  EXPECT_NEAR(r.rms_px, std::sqrt(2) * kNoisePx, 0.01);  // |residual|, two axes
  // In the world frame the table board sets, without any alignment.
  const RigDifference d = compareRigs(r.rig, s.rig, false);
  std::printf(
      "39 cameras, 80 poses, %.2f px noise: RMS %.4f px, centres worst %.4f mm, "
      "orientation worst %.5f deg, reprojection worst %.3f px\n",
      kNoisePx, r.rms_px, d.worst_center_mm, d.worst_rotation_deg, d.worst_reprojection_px);
  EXPECT_LT(d.worst_center_mm, 0.2);
  EXPECT_LT(d.worst_rotation_deg, 0.02);
  for (const auto& q : r.cameras) {
    EXPECT_GT(q.sigma_center_mm, 0) << q.name;
    EXPECT_LT(q.sigma_center_mm, 0.2) << q.name;
  }
}

TEST(RigSolver, CameraWithTooFewViewsIsReportedNotIncluded) {
  Scene s = makeScene(8, 48);
  int kept = 0;
  for (auto& row : s.obs.detections)
    if (!row[3].ids.empty() && ++kept > 3) row[3] = {};
  const CalibrationResult r = calibrateRig(s.obs, quiet());
  EXPECT_FALSE(r.complete());
  EXPECT_FALSE(r.cameras[3].calibrated);
  EXPECT_EQ(r.cameras[3].views, 3);
  EXPECT_THAT(r.cameras[3].problem, HasSubstr("too few views: 3"));
  EXPECT_EQ(r.rig.cameraIndex(s.rig.cameras[3].name), -1);
  EXPECT_EQ(r.rig.cameras.size(), 7u);
  bool warned = false;
  for (const auto& w : r.warnings)
    warned |= w.find(s.rig.cameras[3].name) != std::string::npos;
  EXPECT_TRUE(warned);
  // The others are unaffected.
  EXPECT_LT(compareRigs(r.rig, s.rig, false).worst_center_mm, 0.3);
}

TEST(RigSolver, ACameraWhosePredictedSigmaExceedsItsGoalIsNamedWithTheViewsItLacks) {
  Scene s = makeScene(8, 48);
  int kept = 0;  // camera 3 keeps its first 10 boards, few views but enough to be calibrated
  for (auto& row : s.obs.detections)
    if (!row[3].ids.empty() && ++kept > 10) row[3] = {};
  CalibrationOptions o = quiet();
  o.max_sigma_rotation_deg = o.max_sigma_center_mm = 1e9;  // first, the σ alone
  const CalibrationResult first = calibrateRig(s.obs, o);
  ASSERT_TRUE(first.complete()) << first.cameras[3].problem;
  const int views = first.cameras[3].views;
  double others = 0;
  for (size_t c = 0; c < first.cameras.size(); ++c)
    if (c != 3) others = std::max(others, first.cameras[c].sigma_rotation_deg);
  const double few = first.cameras[3].sigma_rotation_deg;
  std::printf("orientation σ: camera 3 (%d views) %.4f°, the others at most %.4f°\n", views, few,
              others);
  ASSERT_GT(few, others) << "fewer views, a larger σ";
  // A goal between the two: camera 3 alone is named, with its views and the views it lacks
  // (σ falls as 1/√views).
  o.max_sigma_rotation_deg = (few + others) / 2;
  o.max_sigma_center_mm = CalibrationOptions{}.max_sigma_center_mm;
  const CalibrationResult r = calibrateRig(s.obs, o);
  ASSERT_TRUE(r.complete()) << "flagged, still calibrated";
  const int lacks =
      static_cast<int>(std::ceil(views * std::pow(few / o.max_sigma_rotation_deg, 2))) - views;
  EXPECT_THAT(r.cameras[3].problem,
              HasSubstr("from " + std::to_string(views) + " views: about " + std::to_string(lacks) +
                        " more views of the board would bring the orientation within its goal"));
  for (size_t c = 0; c < r.cameras.size(); ++c)
    if (c != 3) {
      EXPECT_EQ(r.cameras[c].problem, "") << r.cameras[c].name;
    }
  bool warned = false;
  for (const auto& w : r.warnings)
    warned |= w.rfind(s.rig.cameras[3].name + ": predicted σ", 0) == 0;
  EXPECT_TRUE(warned);
}

TEST(RigSolver, BoardSeenByOneCameraOnly) {
  Scene s = makeScene(8, 48);
  // Frame sets seen by camera 0 alone still count for its intrinsics.
  int alone = 0;
  for (size_t k = 1; k < s.obs.detections.size() && alone < 5; ++k) {
    auto& row = s.obs.detections[k];
    if (row[0].ids.empty()) continue;
    for (size_t c = 1; c < row.size(); ++c)
      row[c] = {};
    ++alone;
  }
  ASSERT_EQ(alone, 5);
  const CalibrationResult r = calibrateRig(s.obs, quiet());
  EXPECT_TRUE(r.complete());
  EXPECT_LT(compareRigs(r.rig, s.rig, false).worst_center_mm, 0.3);
  // A camera whose every view is of a board no other camera saw cannot be placed.
  Scene t = makeScene(8, 48);
  for (size_t k = 0; k < t.obs.detections.size(); ++k) {
    auto& row = t.obs.detections[k];
    if (row[5].ids.empty()) continue;
    for (size_t c = 0; c < row.size(); ++c)
      if (c != 5) row[c] = {};
  }
  const CalibrationResult u = calibrateRig(t.obs, quiet());
  EXPECT_FALSE(u.cameras[5].calibrated);
  EXPECT_THAT(u.cameras[5].problem, HasSubstr("cannot be placed"));
}

TEST(RigSolver, TableBoardUnseenIsAnError) {
  Scene s = makeScene(6, 12);
  for (auto& d : s.obs.detections[0])
    d = {};
  try {
    calibrateRig(s.obs, quiet());
    ADD_FAILURE() << "calibrated without the table board";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("table frame set 0"));
  }
}

// The record's σ, read back for `calibrate compare`: a rig.yaml without the record, or with a
// damaged one, gives none and no error; a camera's entry without positive σ is left out.
TEST(CalibrationRecord, TheCamerasSigmasAreReadBackAndADamagedRecordGivesNone) {
  const testing::TempDir dir("handscan_sigma_record");
  auto write = [&](const std::string& name, const std::string& record) {
    RigCalibration rig;
    CameraCalibration c;
    c.name = "cam_00";
    c.width = 64;
    c.height = 48;
    rig.cameras.push_back(c);
    const std::filesystem::path p = dir / name;
    saveRig(rig, p);
    std::ofstream(p, std::ios::app) << record;
    return p;
  };
  const auto good = readCameraSigmas(
      write("good.yaml",
            "calibration:\n   cameras:\n      - { name: cam_00, sigma_center_mm: 0.05, "
            "sigma_rotation_deg: 0.01 }\n      - { name: cam_01, sigma_center_mm: -1, "
            "sigma_rotation_deg: 0.01 }\n"));
  ASSERT_EQ(good.size(), 1u) << "cam_01's σ is not positive";
  EXPECT_DOUBLE_EQ(good.at("cam_00").center_mm, 0.05);
  EXPECT_DOUBLE_EQ(good.at("cam_00").rotation_deg, 0.01);
  EXPECT_TRUE(readCameraSigmas(write("none.yaml", "")).empty());
  EXPECT_TRUE(readCameraSigmas(write("scalar.yaml", "calibration: 5\n")).empty());
  EXPECT_TRUE(readCameraSigmas(write("mixed.yaml",
                                     "calibration:\n   cameras:\n      - 7\n      - { name: "
                                     "cam_00, sigma_center_mm: abc }\n"))
                  .empty());
  EXPECT_THROW(readCameraSigmas(dir / "missing.yaml"), std::runtime_error);
}

}  // namespace
}  // namespace handscan::calib
