// A calibration capture recorded as an ordinary session: sim cameras serving a rendered ChArUco
// clip, the daemon recording every frame set with the board named in the session's metadata
// (as `handscanctl session start --purpose calibration --meta board=SPEC` does), then
// `handscan calibrate SESSION` reading the session store, against the clip's true calibration.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "processing/calibration/rig_compare.h"
#include "simulator/calibration_clip.h"
#include "tests/support/board_clip.h"
#include "tests/support/sim_session.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

TEST(CalibrationSession, CalibratesFromTheRecordedSession) {
  const testing::TempDir dir("handscan_calibration_session");
  sim::CalibrationClipOptions o = testing::boardClipOptions(dir / "clip");
  o.projector_poses = 0;  // the cameras' half: the simulated rig serves poses whatever is lit
  sim::generateCalibrationClip(o);
  fs::remove(o.out / "target.yaml");  // the session's metadata must name the board

  DaemonConfig cfg = testing::simClipConfig(o.out, dir / "sessions", o.poses);
  cfg.stages = {};
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec = testing::rawFramesSpec("calibration", static_cast<uint64_t>(o.poses), 5);
  spec.projector = ProjectorMode::kOff;
  spec.metadata = {{"purpose", "calibration"},
                   {"board", o.board.toString()},
                   {"table_origin_mm", [&] {
                      const Eigen::Vector3d t = sim::tableBoardPose(o.board).translation();
                      std::ostringstream os;
                      os.precision(17);
                      os << t.x() << ',' << t.y() << ',' << t.z();
                      return os.str();
                    }()}};
  ASSERT_TRUE(testing::runToLastTrigger(s, spec, 60000));
  ASSERT_EQ(s.counts().complete, static_cast<uint64_t>(o.poses));

  const fs::path out = dir / "est" / "rig.yaml";
  const std::string cmd = std::string(HANDSCAN_PATH) + " calibrate " + s.dir().string() +
                          " --out " + out.string() + " --projector-from " +
                          (o.out / "truth" / "rig.yaml").string() + " --no-report --json > " +
                          (dir / "calibrate.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream f(dir / "calibrate.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_TRUE(j.at("complete").get<bool>());
  EXPECT_EQ(j.at("frame_sets").get<int>(), o.poses);
  EXPECT_EQ(j.at("input").get<std::string>(), s.dir().string());
  // In the world frame the metadata's table origin sets, as from the clip (calibration_test).
  const calib::RigDifference d =
      calib::compareRigs(loadRig(out), loadRig(o.out / "truth" / "rig.yaml"), false);
  EXPECT_TRUE(d.missing.empty());
  EXPECT_LT(d.worst_center_mm, 1.0);
  EXPECT_LT(d.worst_rotation_deg, 0.15);
}

}  // namespace
}  // namespace handscan
