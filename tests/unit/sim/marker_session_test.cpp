// The marker stage in a live session: sim cameras serving a rendered clip, the daemon's graph
// with `pipeline.stages: [markers]`, and results/segments.csv against the clip's truth; and the
// one-shot stage the same way (results/oneshot.csv against the clip's lit pixels, then the
// recorded session's meshes offline).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "drivers/sim/clip.h"
#include "processing/core/mesh.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> csv(const fs::path& p) {
  std::ifstream f(p);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::getline(f, line);
  while (std::getline(f, line)) {
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string c;
    while (std::getline(s, c, ','))
      cells.push_back(c);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    rows.push_back(cells);
  }
  return rows;
}

TEST(MarkerSession, TheDaemonSolvesEverySegmentOfEveryFrameSet) {
  const fs::path dir =
      fs::temp_directory_path() / ("handscan_marker_session_" + std::to_string(::getpid()));
  sim::ClipOptions o;
  o.out = dir / "clip";
  o.poses = 1;
  o.width = 800;
  o.height = 600;
  o.surface_truth = false;
  o.force = true;
  sim::generateClip(o);

  DaemonConfig cfg;
  cfg.source = "marker_session_test";
  cfg.storage_root = dir / "sessions";
  cfg.sim_clip = o.out;
  cfg.sim_poses = 1;
  cfg.cameras_from_clip = true;
  cfg.realtime = false;
  cfg.stages = {"markers"};
  camerasFromClip(cfg);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "markers";
  spec.frames = 3;
  spec.rate_hz = 5;
  spec.raw_frames = true;
  s.start(spec);
  ASSERT_TRUE(s.waitTriggers(10000));
  s.stop();
  ASSERT_EQ(s.counts().complete, 3u);

  std::map<std::string, std::vector<double>> truth;  // pose 0
  for (const auto& r : csv(o.out / "truth" / "segments.csv"))
    if (r[0] == "0")
      for (int k = 2; k < 9; ++k)
        truth[r[1]].push_back(std::stod(r[static_cast<size_t>(k)]));
  const auto rows = csv(s.dir() / "results" / "segments.csv");
  ASSERT_EQ(rows.size(), 3 * truth.size()) << "one row per segment per set";
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 11u);
    EXPECT_EQ(r[10], "1") << "set " << r[0] << " segment " << r[1] << " not solved";
    if (r[10] != "1") continue;
    const auto& t = truth.at(r[1]);
    double dq = 0, dt = 0;
    for (int k = 0; k < 4; ++k)
      dq = std::max(dq,
                    std::abs(std::stod(r[static_cast<size_t>(2 + k)]) - t[static_cast<size_t>(k)]));
    for (int k = 0; k < 3; ++k)
      dt = std::max(
          dt, std::abs(std::stod(r[static_cast<size_t>(6 + k)]) - t[static_cast<size_t>(4 + k)]));
    EXPECT_LT(dq, 0.01) << r[1] << ": quaternion";  // ~1 degree
    EXPECT_LT(dt, 0.5) << r[1] << ": translation (mm)";
  }
  // Offline, the recorded session gives the same motions (it carries calibration and hand).
  const fs::path out = dir / "processed";
  const std::string cmd = std::string(HANDSCAN_PATH) + " process " + s.dir().string() + " --out " +
                          out.string() + " --json > " + (dir / "process.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const auto offline = csv(out / "segments.csv");
  ASSERT_EQ(offline.size(), rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(offline[i][1], rows[i][1]);
    EXPECT_EQ(offline[i][10], "1") << offline[i][1];
    if (offline[i][10] != "1") continue;
    const auto& t = truth.at(offline[i][1]);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(std::stod(offline[i][static_cast<size_t>(6 + k)]), t[static_cast<size_t>(4 + k)],
                  0.5)
          << offline[i][1];
    }
  }
  fs::remove_all(dir);
}

TEST(OneshotSession, TheDaemonDecodesEveryScannerView) {
  const fs::path dir =
      fs::temp_directory_path() / ("handscan_oneshot_session_" + std::to_string(::getpid()));
  sim::ClipOptions o;
  o.out = dir / "clip";
  o.poses = 1;
  o.surface_truth = false;
  o.force = true;
  sim::generateClip(o);  // 1600x1200: the stripes need the full resolution

  DaemonConfig cfg;
  cfg.source = "oneshot_session_test";
  cfg.storage_root = dir / "sessions";
  cfg.sim_clip = o.out;
  cfg.sim_poses = 1;
  cfg.cameras_from_clip = true;
  cfg.realtime = false;
  cfg.stages = {"oneshot"};
  camerasFromClip(cfg);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "oneshot";
  spec.frames = 2;
  spec.rate_hz = 2;
  spec.raw_frames = true;
  s.start(spec);
  ASSERT_TRUE(s.waitTriggers(20000));
  s.stop();
  ASSERT_EQ(s.counts().complete, 2u);
  const auto rows = csv(s.dir() / "results" / "oneshot.csv");
  ASSERT_EQ(rows.size(), 2u * 10u) << "one row per scanner camera per set";
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 4u);
    // Most of what the projector lights in this view is decoded (58-90 % here).
    const cv::Mat lit = cv::imread(
        (o.out / "truth" / "lit" / "pose_0000" / (r[1] + ".png")).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(lit.empty()) << r[1];
    EXPECT_GT(std::stod(r[2]), 0.5 * cv::countNonZero(lit)) << r[1];
    EXPECT_GT(std::stoi(r[3]), 1000) << r[1] << ": mesh triangles";
  }
  // Offline, the recorded session gives a mesh per scanner camera and the fused one.
  const fs::path out = dir / "processed";
  const std::string cmd = std::string(HANDSCAN_PATH) + " process " + s.dir().string() + " --out " +
                          out.string() + " --poses 1 --json > " + (dir / "process.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  int meshes = 0;
  for (const auto& e : fs::directory_iterator(out / "meshes"))
    for (const auto& f : fs::directory_iterator(e.path()))
      meshes += f.path().filename() != "fused.ply";
  EXPECT_EQ(meshes, 10);
  const fs::path set_dir = fs::directory_iterator(out / "meshes")->path();
  EXPECT_GT(readPly(set_dir / "fused.ply").triangles.size(), 10000u);
  fs::remove_all(dir);
}

TEST(MarkerSession, AMarkerStageWithoutAHandModelFailsTheSessionNamingIt) {
  DaemonConfig cfg;
  cfg.source = "marker_session_test";
  cfg.storage_root = fs::temp_directory_path() / ("handscan_nohand_" + std::to_string(::getpid()));
  cfg.stages = {"markers"};
  cfg.hand_model = "/nonexistent/hand.yaml";
  cfg.calibration = "/nonexistent/rig.yaml";
  CameraEntry e;
  e.config.name = "cam_00";
  e.config.id = "SIM0";
  e.config.width = 640;  // the synthetic frames' size
  e.config.height = 480;
  cfg.cameras.push_back(e);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "nohand";
  spec.frames = 1;
  spec.rate_hz = 5;
  try {
    s.start(spec);
    ADD_FAILURE() << "expected a failure";
  } catch (const SessionError& err) {
    EXPECT_NE(std::string(err.what()).find("pipeline.stages: markers"), std::string::npos)
        << err.what();
    EXPECT_NE(std::string(err.what()).find("/nonexistent/rig.yaml"), std::string::npos)
        << err.what();
  }
  EXPECT_EQ(s.state(), SessionState::kFailed);
  fs::remove_all(cfg.storage_root);
}

}  // namespace
}  // namespace handscan
