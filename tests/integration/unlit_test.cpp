// The projector strobe reaches the pictures: a clip rendered with --unlit gives the sim cameras
// a dark-projector frame, and a session that lights every second trigger records the pattern
// on exactly those frames.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/calibration.h"
#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "drivers/camera/sim/sim_frame_source.h"
#include "recording/recording.h"
#include "simulator/clip.h"
#include "tests/support/sim_session.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

// Mean level of `img` where `mask` is set.
double meanIn(const cv::Mat& img, const cv::Mat& mask) {
  return cv::mean(img, mask)[0];
}

TEST(UnlitFrames, TheProjectorPatternShowsOnlyOnLitTriggers) {
  const testing::TempDir dir("handscan_unlit");
  sim::ClipOptions o;
  o.out = dir / "clip";
  o.poses = 1;
  o.cameras = 2;  // camera 0 is a scanner
  o.width = 320;
  o.height = 240;
  o.surface_truth = false;
  o.unlit = true;
  o.force = true;
  sim::generateClip(o);
  const RigCalibration rig = loadRig(o.out / "rig.yaml");
  const std::string scanner = rig.cameras[0].name;
  ASSERT_EQ(rig.cameras[0].role, CameraRole::kScanner);

  const SimFrameSource source(o.out, {scanner, rig.cameras[1].name}, 1);
  ASSERT_TRUE(source.hasUnlit());
  // Where the projector's light falls on the hand (the clip's truth mask), the lit frame is
  // much brighter than the dark-projector one; elsewhere they hardly differ.
  const cv::Mat lit_mask = cv::imread((o.out / "truth/lit/pose_0000" / (scanner + ".png")).string(),
                                      cv::IMREAD_GRAYSCALE);
  ASSERT_GT(cv::countNonZero(lit_mask), 1000);
  cv::Mat dark_mask;
  cv::bitwise_not(lit_mask, dark_mask);
  const cv::Mat& lit = source.frame(0, 0, true);
  const cv::Mat& unlit = source.frame(0, 0, false);
  // 24 vs 13 measured (g++ -O3), 23.9 vs 12.8 (clang -O2, make asan): the ratio, not an offset
  // that the two builds' noise straddles.
  EXPECT_GT(meanIn(lit, lit_mask), 1.5 * meanIn(unlit, lit_mask));
  EXPECT_LT(std::abs(meanIn(lit, dark_mask) - meanIn(unlit, dark_mask)), 5);

  // A session lighting every second trigger records the unlit frame on the others.
  DaemonConfig cfg;
  cfg.source = "unlit_test";
  cfg.storage_root = dir / "sessions";
  cfg.sim_clip = o.out;
  cfg.sim_poses = 1;
  cfg.projector = ProjectorMode::kEveryNth;
  cfg.projector_every = 2;
  cfg.realtime = false;
  for (const auto& cam : rig.cameras) {
    CameraEntry e;
    e.config.name = cam.name;
    e.config.id = cam.name;
    e.config.width = o.width;
    e.config.height = o.height;
    cfg.cameras.push_back(e);
  }
  auto devices = buildRig(cfg);
  Session s(cfg, devices.get());
  ASSERT_TRUE(testing::runToLastTrigger(s, testing::rawFramesSpec("strobe", 4, 20), 5000));
  ASSERT_EQ(s.counts().complete, 4u);
  // The frames as the session store recorded them.
  const store::Recording recording(s.dir());
  ASSERT_EQ(recording.sets().size(), 4u);
  const size_t cam = static_cast<size_t>(
      std::find(recording.cameras().begin(), recording.cameras().end(), scanner) -
      recording.cameras().begin());
  ASSERT_LT(cam, recording.cameras().size());
  for (int k = 0; k < 4; ++k) {
    const std::string set = "set " + std::to_string(k);
    const cv::Mat got = recording.images(recording.sets()[static_cast<size_t>(k)])[cam];
    ASSERT_FALSE(got.empty()) << set;
    const bool was_lit = k % 2 == 0;
    // The recording knows which sets were lit (triggers.csv): the projector's calibration
    // pairs them with the room-lit ones.
    EXPECT_EQ(recording.sets()[static_cast<size_t>(k)].projector_lit, was_lit) << set;
    EXPECT_EQ(cv::norm(got, source.frame(0, 0, was_lit), cv::NORM_INF), 0) << set;
    EXPECT_GT(cv::norm(got, source.frame(0, 0, !was_lit), cv::NORM_INF), 0) << set;
  }
}

}  // namespace
}  // namespace handscan
