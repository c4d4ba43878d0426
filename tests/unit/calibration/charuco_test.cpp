// The ChArUco board: its specification's errors, and its corners as rendered by the simulator
// and detected, against OpenCV's own projectPoints of the true corners.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "processing/calibration/board.h"
#include "processing/calibration/capture.h"
#include "simulator/calibration_clip.h"
#include "simulator/effects.h"
#include "simulator/rig_layout.h"
#include "tests/support/error_of.h"
#include "tests/support/opencv_projection.h"
#include "tests/support/temp_dir.h"

namespace handscan::calib {
namespace {
using ::testing::HasSubstr;

std::string specError(const std::string& text) {
  try {
    parseBoardSpec(text);
  } catch (const BoardSpecError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(BoardSpec, ParsesTheCompactForm) {
  const BoardSpec b = parseBoardSpec("charuco:11x8:15:11.5:DICT_4X4_100");
  EXPECT_EQ(b.squares_x, 11);
  EXPECT_EQ(b.squares_y, 8);
  EXPECT_DOUBLE_EQ(b.square_mm, 15);
  EXPECT_DOUBLE_EQ(b.marker_mm, 11.5);
  EXPECT_EQ(b.dictionary, "DICT_4X4_100");
  EXPECT_DOUBLE_EQ(b.margin_mm, BoardSpec{}.margin_mm);
  EXPECT_EQ(parseBoardSpec(b.toString()).toString(), b.toString());
  EXPECT_DOUBLE_EQ(parseBoardSpec("charuco:11x8:15:11.5:DICT_4X4_100:25").margin_mm, 25);
  EXPECT_EQ(b.corners(), 70);
}

TEST(BoardSpec, CorruptedSpecificationsNameTheField) {
  EXPECT_THAT(specError("charuco:9x7:20:25"), HasSubstr("marker_mm"));
  EXPECT_THAT(specError("charuco:9x7:20:25"), HasSubstr("25"));
  EXPECT_THAT(specError("charuco:9xseven:20:15"), HasSubstr("squares_y"));
  EXPECT_THAT(specError("charuco:9x7:2O:15"), HasSubstr("square_mm"));
  EXPECT_THAT(specError("charuco:9x7:20:15:DICT_FOO"), HasSubstr("unknown 'DICT_FOO'"));
  EXPECT_THAT(specError("charuco:40x40:20:15:DICT_4X4_50"), HasSubstr("the board needs 800"));
  EXPECT_THAT(specError("charuco:2x7:20:15"), HasSubstr("squares_x"));
  EXPECT_THAT(specError("chessboard:9x7:20:15"), HasSubstr("type"));
  EXPECT_THAT(specError("charuco:9x7:20"), HasSubstr("format"));
  EXPECT_THAT(specError("charuco:9x7:20:15:DICT_5X5_100:-3"), HasSubstr("margin_mm"));
  EXPECT_THAT(specError("charuco:9x7:20:15:DICT_5X5_100:wide"), HasSubstr("margin_mm"));
}

TEST(BoardSpec, CorruptedFilesNameTheFileAndField) {
  const testing::TempDir dir("charuco_test");
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  };
  const std::string missing = write("a.yaml", "type: charuco\nsquares_x: 9\nsquare_mm: 20\n");
  EXPECT_THAT(specError(missing), HasSubstr(missing));
  EXPECT_THAT(specError(missing), HasSubstr("squares_y: missing"));
  const std::string typed = write(
      "b.yaml", "type: charuco\nsquares_x: nine\nsquares_y: 7\nsquare_mm: 20\nmarker_mm: 15\n");
  EXPECT_THAT(specError(typed), HasSubstr("squares_x: not a valid value: 'nine'"));
  const std::string broken = write("c.yaml", "type: charuco\nsquares_x: [9\n");
  EXPECT_THAT(specError(broken), HasSubstr(broken));
  // A target file: the board's fields and the table's.
  const std::string target = write("target.yaml",
                                   "target: charuco\nboard: {type: charuco, squares_x: 9, "
                                   "squares_y: 7, square_mm: 20, marker_mm: 15}\n"
                                   "table: {frame_set: 0, origin_mm: [1, 2]}\n");
  testing::expectThrowsWith<BoardSpecError>([&] { loadTarget(target); }, "table.origin_mm",
                                            "accepted a two-element origin");
  const std::string board = write("target2.yaml",
                                  "target: charuco\nboard: {type: charuco, squares_x: 9, "
                                  "squares_y: 7, square_mm: 20, marker_mm: 21}\n");
  testing::expectThrowsWith<BoardSpecError>([&] { loadTarget(board); }, "board: marker_mm",
                                            "accepted a marker larger than its square");
}

// Rendered with noise and blur, detected, against cv::projectPoints of the true corners with
// the true camera: no bias, and a spread well inside the calibration's goal.
// The simulated rig and the default board with its texture (20 px/mm), for rendered views.
struct BoardScene {
  RigCalibration rig = sim::makeRig(sim::RigOptions{});
  BoardSpec spec;
  CharucoBoard board{spec};
  cv::Mat texture = board.draw(20);
};

TEST(CharucoDetection, RenderedCornersMatchOpenCvProjection) {
  const BoardScene scene;
  const auto& [rig, spec, board, texture] = scene;
  sim::RenderOptions opt;
  double sum_dx = 0, sum_dy = 0, sum2 = 0;
  int n = 0, views = 0;
  for (int k = 1; k <= 6; ++k) {
    const Eigen::Isometry3d T = sim::calibrationBoardPose(rig, spec, k, 3);
    const auto& cam = rig.cameras[static_cast<size_t>(k - 1)];
    opt.noise_seed = static_cast<uint64_t>(k);
    const cv::Mat image = sim::renderBoardView(cam, board, texture, 20, T, opt);
    const BoardDetection d = board.detect(toGray(image));
    if (d.ids.size() < 20) continue;
    ++views;
    std::vector<Eigen::Vector3d> world;
    for (int id : d.ids)
      world.push_back(T * board.corner(id));
    const std::vector<cv::Point2f> expected = testing::projectWithOpenCv(cam, world);
    for (size_t i = 0; i < d.ids.size(); ++i) {
      const double dx = d.pixels[i].x() - expected[i].x, dy = d.pixels[i].y() - expected[i].y;
      sum_dx += dx;
      sum_dy += dy;
      sum2 += dx * dx + dy * dy;
      ++n;
    }
  }
  ASSERT_GE(views, 4);
  const double rms = std::sqrt(sum2 / n), bx = sum_dx / n, by = sum_dy / n;
  std::printf(
      "detection against projectPoints: %d corners in %d views, bias (%.4f, %.4f) px, "
      "RMS %.4f px\n",
      n, views, bx, by, rms);
  EXPECT_LT(std::abs(bx), 0.03);
  EXPECT_LT(std::abs(by), 0.03);
  EXPECT_LT(rms, 0.12);
}

// The lens's thin prism in a calibration clip (sim::LensModel, made ten times the `realistic`
// value to stand out of the detection's noise): pixel x receives the ray of the five-coefficient
// model's pixel x − δ(x), so a corner that projectPoints puts at p is found at the fixed point
// x = p + δ(x); far from p itself.
TEST(CharucoDetection, ThinPrismMovesRenderedCornersToItsFixedPoint) {
  const BoardScene scene;
  const auto& [rig, spec, board, texture] = scene;
  sim::RenderOptions opt;
  opt.effects.defocus = false;  // the prism alone
  opt.lens = sim::LensModel{};
  opt.lens->thin_prism = 5e-3;
  double moved2 = 0, fixed2 = 0;
  int n = 0;
  for (int k = 1; k <= 6; ++k) {
    const Eigen::Isometry3d T = sim::calibrationBoardPose(rig, spec, k, 3);
    const auto& cam = rig.cameras[static_cast<size_t>(k - 1)];
    opt.lens->thin_prism_angle = 0.7 * k;
    opt.noise_seed = static_cast<uint64_t>(k);
    const cv::Mat image = sim::renderBoardView(cam, board, texture, 20, T, opt);
    const BoardDetection d = board.detect(toGray(image));
    if (d.ids.size() < 20) continue;
    std::vector<Eigen::Vector3d> world;
    for (int id : d.ids)
      world.push_back(T * board.corner(id));
    const std::vector<cv::Point2f> expected = testing::projectWithOpenCv(cam, world);
    for (size_t i = 0; i < d.ids.size(); ++i) {
      const Eigen::Vector2d p(expected[i].x, expected[i].y);
      Eigen::Vector2d x = p;
      for (int it = 0; it < 8; ++it)
        x = p + (x - sim::thinPrismSource(*opt.lens, cam, x.x(), x.y()));
      moved2 += (d.pixels[i] - p).squaredNorm();
      fixed2 += (d.pixels[i] - x).squaredNorm();
      ++n;
    }
  }
  ASSERT_GT(n, 100);
  const double moved = std::sqrt(moved2 / n), fixed = std::sqrt(fixed2 / n);
  std::printf(
      "thin prism 5e-3: corners %.3f px RMS from projectPoints, %.3f px from the fixed "
      "point (%d corners)\n",
      moved, fixed, n);
  EXPECT_GT(moved, 0.3);
  EXPECT_LT(fixed, 0.12);
}

}  // namespace
}  // namespace handscan::calib
