// The projector's calibration on stripe columns that OpenCV's projectPoints gives for points on
// board poses facing the simulated projector, plus noise: what it recovers from a nominal
// projector a few millimetres and tenths of a degree off, what it holds, and what it leaves out.
#include "processing/calibration/projector_solver.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "processing/calibration/rig_compare.h"
#include "simulator/calibration_clip.h"
#include "simulator/rig_layout.h"
#include "tests/support/opencv_projection.h"

namespace handscan::calib {
namespace {
using ::testing::HasSubstr;

// Stripe centres scatter by about this (projector pixels) on the rendered clips.
constexpr double kNoisePx = 0.06;

struct Scene {
  PinholeModel truth, nominal;
  ProjectorCapture capture;
};

// Points of the board's white margin at `sets` projector poses, lit by the true projector, and
// (with `edges`) where the pattern's top and bottom rows end on it, scattered by 0.1 mm.
Scene makeScene(int sets, bool edges = true, uint64_t seed = 1) {
  Scene s;
  const RigCalibration rig = sim::makeRig({});
  s.truth = rig.projector;
  s.nominal = sim::nominalProjector(rig.projector, seed);
  const BoardSpec b;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0, kNoisePx);
  for (int j = 0; j < sets; ++j) {
    const Eigen::Isometry3d T = sim::projectorBoardPose(rig, b, j, seed);
    std::vector<Eigen::Vector3d> world;
    for (double a = -b.margin_mm + 3; a < b.widthMm() + b.margin_mm - 3; a += 3)
      for (double c = -b.margin_mm + 3; c < b.heightMm() + b.margin_mm - 3; c += 3) {
        const bool squares = a > -3 && a < b.widthMm() + 3 && c > -3 && c < b.heightMm() + 3;
        if (!squares) world.push_back(T * Eigen::Vector3d(a, c, 0));
      }
    const std::vector<cv::Point2f> px = testing::projectWithOpenCv(s.truth, world);
    for (size_t i = 0; i < px.size(); ++i) {
      if (px[i].x < 0 || px[i].y < 0 || px[i].x > s.truth.width - 1 || px[i].y > s.truth.height - 1)
        continue;
      s.capture.observations.push_back({world[i], px[i].x + noise(rng), 2 * j + 1, 0});
    }
    if (!edges) continue;
    std::normal_distribution<double> scatter(0, 0.1);
    const Eigen::Vector3d n = T.linear().col(2);
    for (const double row : {-0.5, s.truth.height - 0.5})
      for (double u = 0; u < s.truth.width; u += 8) {
        const Eigen::Vector3d d = s.truth.pixelRay(u, row), C = s.truth.center();
        const Eigen::Vector3d X = C + (n.dot(T.translation() - C) / n.dot(d)) * d;
        const Eigen::Vector3d ab = T.inverse() * X;
        const bool paper = ab.x() > -b.margin_mm && ab.x() < b.widthMm() + b.margin_mm &&
                           ab.y() > -b.margin_mm && ab.y() < b.heightMm() + b.margin_mm;
        const bool squares =
            ab.x() > 0 && ab.x() < b.widthMm() && ab.y() > 0 && ab.y() < b.heightMm();
        if (!paper || squares) continue;
        // The second drawn first, as g++ evaluated the operands when the thresholds were set.
        const double s1 = scatter(rng), s0 = scatter(rng);
        const Eigen::Vector3d along = T.linear().col(0) * s0 + T.linear().col(1) * s1;
        s.capture.edges.push_back({X + along, 2 * j + 1, 0});
      }
  }
  return s;
}

RigCalibration withProjector(const PinholeModel& p) {
  RigCalibration r;
  r.projector = p;
  return r;
}

TEST(ProjectorSolver, TheStripesAloneFixAllButThePositionAlongThem) {
  const Scene s = makeScene(10, false);
  const ProjectorCalibration r = calibrateProjector(s.capture, s.nominal);
  const DeviceDifference before =
      compareRigs(withProjector(s.nominal), withProjector(s.truth), false).projector;
  const DeviceDifference d =
      compareRigs(withProjector(r.projector), withProjector(s.truth), false).projector;
  std::printf("nominal: across %.3f mm, along %.3f mm, %.3f deg, columns %.2f px\n",
              before.center_across_mm, before.center_along_mm, before.rotation_deg,
              before.column_px);
  std::printf(
      "calibrated: across %.4f mm, along %.3f mm, %.5f deg, fx %.3f px, columns %.3f px, "
      "RMS %.4f px, sigma %.4f mm %.5f deg\n",
      d.center_across_mm, d.center_along_mm, d.rotation_deg, d.focal_px, d.column_px, r.rms_px,
      r.sigma_center_mm, r.sigma_rotation_deg);
  ASSERT_GT(before.column_px, 5);  // the nominal is far enough off to matter
  EXPECT_LT(d.center_across_mm, 0.2);
  EXPECT_LT(d.rotation_deg, 0.02);
  EXPECT_LT(d.column_px, 0.1);
  EXPECT_NEAR(r.rms_px, kNoisePx, 0.01);
  EXPECT_EQ(r.dropped, 0);
  // The centre's position along the stripes is the nominal's: t.y is not changed.
  EXPECT_DOUBLE_EQ(r.projector.t.y(), s.nominal.t.y());
  EXPECT_DOUBLE_EQ(r.projector.K(1, 2), s.nominal.K(1, 2));
  EXPECT_GT(r.sigma_center_mm, 0);
  EXPECT_LT(r.sigma_center_mm, 0.2);
  EXPECT_FALSE(r.rows);
  EXPECT_THAT(r.held, HasSubstr("along the stripes"));
  EXPECT_THAT(r.warnings, ::testing::Contains(HasSubstr("along the stripes is the nominal's")));
}

TEST(ProjectorSolver, ThePatternsEdgesFixTheRest) {
  const Scene s = makeScene(10);
  const ProjectorCalibration r = calibrateProjector(s.capture, s.nominal);
  const DeviceDifference d =
      compareRigs(withProjector(r.projector), withProjector(s.truth), false).projector;
  std::printf(
      "calibrated: centre %.4f mm (along %.4f), %.5f deg, fx %.3f, pp %.3f px, %d edge "
      "points RMS %.3f rows\n",
      d.center_mm, d.center_along_mm, d.rotation_deg, d.focal_px, d.principal_px, r.edge_points,
      r.edge_rms_rows);
  ASSERT_TRUE(r.rows);
  EXPECT_GT(r.edge_points, 500);
  EXPECT_EQ(r.edge_dropped, 0);
  EXPECT_LT(d.center_mm, 0.2);
  EXPECT_LT(d.rotation_deg, 0.02);
  EXPECT_LT(d.column_px, 0.1);
  EXPECT_LT(std::abs(r.projector.K(1, 2) - s.truth.K(1, 2)), 1.0);
  // Both edges seen: fy is fitted too, no longer the nominal's (1.5 % off).
  EXPECT_TRUE(r.fy_fitted);
  EXPECT_LT(std::abs(r.projector.K(1, 1) - s.truth.K(1, 1)), 1.0);
  EXPECT_THAT(r.held, ::testing::Not(HasSubstr("along the stripes")));
  EXPECT_THAT(r.held, ::testing::Not(HasSubstr("fy")));
}

TEST(ProjectorSolver, MisreadStripesAndAMovedBoardAreLeftOut) {
  Scene s = makeScene(10);
  std::mt19937_64 rng(5);
  int misread = 0;
  for (auto& o : s.capture.observations) {
    if (rng() % 50 == 0) {
      o.column += 9;  // read as the next stripe: one period off
      ++misread;
    }
    // The board moved 2 mm after its room-lit frame set: its points are not where the
    // cameras put them.
    if (o.frame_set == 7) o.world.z() += 2;
  }
  const ProjectorCalibration r = calibrateProjector(s.capture, s.nominal);
  EXPECT_GE(r.dropped, misread);
  bool set7_out = false;
  for (const auto& f : r.sets)
    if (f.frame_set == 7) set7_out = !f.used;
  EXPECT_TRUE(set7_out);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_THAT(r.warnings[0], HasSubstr("frame set 7"));
  const DeviceDifference d =
      compareRigs(withProjector(r.projector), withProjector(s.truth), false).projector;
  EXPECT_LT(d.center_across_mm, 0.2);
  EXPECT_LT(d.rotation_deg, 0.02);
}

TEST(ProjectorSolver, TooFewSetsIsAnError) {
  const Scene s = makeScene(2);
  try {
    calibrateProjector(s.capture, s.nominal);
    FAIL() << "two sets were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("2 projector-lit frame sets"));
    EXPECT_THAT(e.what(), HasSubstr("at least 4"));
  }
}

}  // namespace
}  // namespace handscan::calib
