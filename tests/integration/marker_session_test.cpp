// The marker stage in a live session: sim cameras serving a rendered clip, the daemon's graph
// with `pipeline.stages: [markers]`, and results/segments.csv against the clip's truth; and the
// one-shot stage the same way (results/oneshot.csv against the clip's lit pixels, then the
// recorded session's meshes offline). Offline, the recorded session read back through the
// store: `handscan process` (outputs by seq, gaps kept, an existing --out refused) and
// `handscan export` (the frames the cameras served).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "core/mesh.h"
#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "processing/markers/c3d.h"
#include "simulator/clip.h"
#include "store/layout.h"
#include "store/record.h"
#include "tests/support/csv.h"
#include "tests/support/sim_session.h"
#include "tests/support/small_clip.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> csv(const fs::path& p) {
  return testing::csvRows(p);
}

// Runs a command line; returns its exit status (-1 when it did not exit).
int run(const std::string& cmd) {
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  return {std::istreambuf_iterator<char>(f), {}};
}

std::string firstLine(const fs::path& p) {
  std::ifstream f(p);
  std::string line;
  std::getline(f, line);
  return line;
}

TEST(MarkerSession, TheDaemonSolvesEverySegmentOfEveryFrameSet) {
  const testing::TempDir tmp("handscan_marker_session");
  const fs::path& dir = tmp.path();
  const fs::path clip = dir / "clip";
  testing::renderSmallClip(clip, 1, 800, 600);

  DaemonConfig cfg = testing::simClipConfig(clip, dir / "sessions", 1);
  cfg.stages = {"markers"};
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  ASSERT_TRUE(testing::runToLastTrigger(s, testing::rawFramesSpec("markers", 3, 5), 10000));
  ASSERT_EQ(s.counts().complete, 3u);

  std::map<std::string, std::vector<double>> truth;  // pose 0
  for (const auto& r : csv(clip / "truth" / "segments.csv"))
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
  // Columns named as the daemon's, results by the sets' own numbers, all sets accounted for.
  EXPECT_EQ(firstLine(out / "segments.csv"), firstLine(s.dir() / "results" / "segments.csv"));
  EXPECT_EQ(firstLine(out / "markers.csv").rfind("seq,", 0), 0u) << firstLine(out / "markers.csv");
  for (size_t i = 0; i < offline.size(); ++i)
    EXPECT_EQ(offline[i][0], rows[i][0]) << "row " << i;
  const auto summary = nlohmann::json::parse(slurp(dir / "process.json"));
  EXPECT_EQ(summary["sets"], 3);
  EXPECT_TRUE(summary["sets_without_frames"].empty()) << summary["sets_without_frames"];
  const C3dTrajectories c3d = readC3d(out / "markers.c3d");
  EXPECT_EQ(c3d.frames.size(), 3u);
  EXPECT_DOUBLE_EQ(c3d.frame_rate_hz, 5) << "the session's trigger rate";

  // An existing --out is refused and left as it was; --force replaces it once complete.
  const std::string before = slurp(out / "segments.csv");
  fs::remove(out / "markers.c3d");
  const std::string again = std::string(HANDSCAN_PATH) + " process " + s.dir().string() +
                            " --out " + out.string() + " --no-oneshot --json > /dev/null 2>&1";
  EXPECT_EQ(run(again), 2) << again;
  EXPECT_EQ(slurp(out / "segments.csv"), before);
  EXPECT_FALSE(fs::exists(out / "markers.c3d")) << "nothing written into the existing folder";
  EXPECT_EQ(run(std::string(HANDSCAN_PATH) + " process " + s.dir().string() + " --out " +
                (dir / "other").string() + " --poses -3 > /dev/null 2>&1"),
            2)
      << "a negative count is bad usage, not 'all'";
  EXPECT_FALSE(fs::exists(dir / "other"));
  EXPECT_EQ(run(std::string(HANDSCAN_PATH) + " process " + s.dir().string() + " --out " +
                out.string() + " --no-oneshot --force > /dev/null 2>&1"),
            0);
  EXPECT_TRUE(fs::exists(out / "markers.c3d"));
  EXPECT_FALSE(fs::exists(out / "meshes")) << "a forced run replaces the folder, never mixes";
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".partial-"), std::string::npos) << e.path();
}

// A session recorded with lz4 from a two-pose clip: `handscan export` gives, for trigger seq s,
// the clip frames of pose s % 2 pixel for pixel; with sets missing from the store,
// `handscan process` lists them with their cause and keeps them as invalid C3D frames.
TEST(MarkerSession, ExportGivesTheServedFramesAndProcessKeepsTheGaps) {
  const testing::TempDir dir("handscan_export_session");
  const fs::path clip = dir / "clip";
  testing::renderSmallClip(clip, 2, 800, 600);

  DaemonConfig cfg = testing::simClipConfig(clip, dir / "sessions", 2);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec = testing::rawFramesSpec("export", 6, 10);
  spec.codec = store::Codec::kLz4;
  ASSERT_TRUE(testing::runToLastTrigger(s, spec, 10000));
  ASSERT_EQ(s.counts().complete, 6u);

  const fs::path png = dir / "png";
  const std::string cmd = std::string(HANDSCAN_PATH) + " export " + s.dir().string() +
                          " --frames png --out " + png.string() + " --json > " +
                          (dir / "export.json").string();
  ASSERT_EQ(run(cmd), 0) << cmd;
  const auto summary = nlohmann::json::parse(slurp(dir / "export.json"));  // stdout: JSON only
  EXPECT_EQ(summary["sets_exported"], 6);
  EXPECT_EQ(summary["frames"], 6 * cfg.cameras.size());
  EXPECT_TRUE(summary["sets_without_frames"].empty());
  size_t compared = 0;
  for (uint64_t seq = 0; seq < 6; ++seq) {
    char set[32], pose[32];
    std::snprintf(set, sizeof set, "set_%06llu", static_cast<unsigned long long>(seq));
    std::snprintf(pose, sizeof pose, "pose_%04llu", static_cast<unsigned long long>(seq % 2));
    for (const auto& cam : cfg.cameras) {
      const std::string name = cam.config.name + ".png";
      const cv::Mat got = cv::imread((png / set / name).string(), cv::IMREAD_UNCHANGED);
      const cv::Mat want =
          cv::imread((clip / "frames" / pose / name).string(), cv::IMREAD_UNCHANGED);
      ASSERT_FALSE(got.empty()) << set << "/" << name;
      ASSERT_EQ(got.type(), want.type()) << set << "/" << name << ": the mosaic as captured";
      ASSERT_EQ(got.size(), want.size());
      EXPECT_EQ(cv::countNonZero(got != want), 0) << set << "/" << name;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 6 * cfg.cameras.size());
  EXPECT_EQ(run(cmd), 2) << "an existing --out is refused";

  // The store lost set 2 (dropped for a backlog) and never committed set 4.
  const fs::path log = s.dir() / "sets.jsonl";
  std::stringstream in(slurp(log));
  std::string line, kept;
  while (std::getline(in, line)) {
    auto l = store::decodeSetLine(line);
    ASSERT_TRUE(l) << line;
    if (l->seq == 4) continue;
    if (l->seq == 2) {
      l->records.clear();
      l->outcome.clear();
      l->dropped = store::kDropBacklog;
    }
    kept += store::encodeSetLine(*l) + "\n";
  }
  std::ofstream(log) << kept;
  const fs::path out = dir / "processed";
  const std::string process = std::string(HANDSCAN_PATH) + " process " + s.dir().string() +
                              " --out " + out.string() + " --no-oneshot --json > " +
                              (dir / "process.json").string();
  // What it holds is processed; the exit status says the recording is not whole, and why.
  ASSERT_EQ(run(process), 1) << process;
  const auto j = nlohmann::json::parse(slurp(dir / "process.json"));
  EXPECT_EQ(j["sets"], 4);
  ASSERT_EQ(j["incomplete"].size(), 2u) << j["incomplete"].dump();
  EXPECT_EQ(j["incomplete"][0], "2 of 6 sets without frames (1 not_recorded, 1 store_backlog)");
  EXPECT_NE(j["incomplete"][1].get<std::string>().find(
                "1 sets framesets.csv says were recorded have no line in"),
            std::string::npos)
      << j["incomplete"][1];
  EXPECT_NE(j["incomplete"][1].get<std::string>().find("handscan session repair"),
            std::string::npos);
  EXPECT_EQ(j["sets_without_frames"], nlohmann::json::parse(R"([{"seq":2,"cause":"store_backlog"},
                                      {"seq":4,"cause":"not_recorded"}])"));
  EXPECT_EQ(nlohmann::json::parse(slurp(out / "accuracy.json"))["sets_without_frames"],
            j["sets_without_frames"]);
  const C3dTrajectories c3d = readC3d(out / "markers.c3d");
  ASSERT_EQ(c3d.frames.size(), 6u) << "one frame per seq from the first to the last";
  EXPECT_DOUBLE_EQ(c3d.frame_rate_hz, 10);
  for (size_t f = 0; f < c3d.frames.size(); ++f) {
    size_t valid = 0;
    for (const auto& p : c3d.frames[f])
      valid += p.valid;
    if (f == 2 || f == 4)
      EXPECT_EQ(valid, 0u) << "gap frame " << f << " is explicit";
    else
      EXPECT_GT(valid, c3d.labels.size() / 2) << "frame " << f;
  }
  std::set<std::string> seqs;
  for (const auto& r : csv(out / "segments.csv"))
    seqs.insert(r[0]);
  EXPECT_EQ(seqs, (std::set<std::string>{"0", "1", "3", "5"}));
  // --verify sees set 4 recorded in framesets.csv and missing from the log, and names repair;
  // repair recovers it from the segments, and then the session verifies.
  const std::string show = std::string(HANDSCAN_PATH) + " session show " + s.dir().string() +
                           " --verify > " + (dir / "show.txt").string() + " 2>&1";
  EXPECT_EQ(run(show), 1) << slurp(dir / "show.txt");
  EXPECT_NE(slurp(dir / "show.txt").find("CONTRADICTION: 1 sets framesets.csv says were recorded"),
            std::string::npos)
      << slurp(dir / "show.txt");
  ASSERT_EQ(
      run(std::string(HANDSCAN_PATH) + " session repair " + s.dir().string() + " > /dev/null 2>&1"),
      0);
  EXPECT_EQ(run(show), 0) << slurp(dir / "show.txt");
  // A record whose payload no longer matches its CRC: export writes the rest, names the record
  // and exits 1 (it used to exit 0 with one line on stderr).
  {
    const fs::path seg = s.dir() / "frames" / cfg.cameras[3].config.name / "seg_000000.hsr";
    std::fstream f(seg, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(store::kHeaderBytes + 64));
    f.put('\x5a');
  }
  const std::string damaged = std::string(HANDSCAN_PATH) + " export " + s.dir().string() +
                              " --frames png --out " + (dir / "png2").string() +
                              " > /dev/null 2> " + (dir / "export.err").string();
  EXPECT_EQ(run(damaged), 1) << slurp(dir / "export.err");
  EXPECT_NE(slurp(dir / "export.err").find("payload CRC mismatch"), std::string::npos)
      << slurp(dir / "export.err");
  EXPECT_NE(slurp(dir / "export.err").find("1 camera frames could not be read"), std::string::npos)
      << slurp(dir / "export.err");
}

// RGB8 cameras: the store keeps RGB bytes, the export gives the colour PNG the clip holds.
TEST(MarkerSession, AnRgbSessionExportsTheClipsColourFrames) {
  const testing::TempDir dir("handscan_rgb_session");
  sim::ClipOptions o = testing::smallClipOptions(dir / "clip", 1, 320, 240);
  o.cameras = 4;
  o.format = PixelFormat::kRGB8;
  sim::generateClip(o);

  DaemonConfig cfg = testing::simClipConfig(o.out, dir / "sessions", 1);
  cfg.cameras_from_clip = false;  // the cameras as listed here, set to the clip's RGB8
  for (auto& cam : cfg.cameras)
    cam.config.pixel_format = PixelFormat::kRGB8;
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  ASSERT_TRUE(testing::runToLastTrigger(s, testing::rawFramesSpec("rgb", 2, 10), 10000));

  const fs::path png = dir / "png";
  const std::string cmd = std::string(HANDSCAN_PATH) + " export " + s.dir().string() +
                          " --frames png --out " + png.string() + " > /dev/null 2>&1";
  ASSERT_EQ(run(cmd), 0) << cmd;
  for (const char* set : {"set_000000", "set_000001"})
    for (const auto& cam : cfg.cameras) {
      const std::string name = cam.config.name + ".png";
      const cv::Mat got = cv::imread((png / set / name).string(), cv::IMREAD_UNCHANGED);
      const cv::Mat want =
          cv::imread((o.out / "frames" / "pose_0000" / name).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(got.type(), CV_8UC3) << set << "/" << name;
      ASSERT_EQ(got.size(), want.size());
      cv::Mat diff;
      cv::absdiff(got, want, diff);
      EXPECT_EQ(cv::countNonZero(diff.reshape(1)), 0) << set << "/" << name << ": colours swapped?";
    }
}

TEST(OneshotSession, TheDaemonDecodesEveryScannerView) {
  const testing::TempDir dir("handscan_oneshot_session");
  const fs::path clip = dir / "clip";
  testing::renderSmallClip(clip, 1, 1600, 1200);  // the stripes need the full resolution

  DaemonConfig cfg = testing::simClipConfig(clip, dir / "sessions", 1);
  cfg.stages = {"oneshot"};
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  ASSERT_TRUE(testing::runToLastTrigger(s, testing::rawFramesSpec("oneshot", 2, 2), 20000));
  ASSERT_EQ(s.counts().complete, 2u);
  const auto rows = csv(s.dir() / "results" / "oneshot.csv");
  ASSERT_EQ(rows.size(), 2u * 10u) << "one row per scanner camera per set";
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 4u);
    // Most of what the projector lights in this view is decoded (58-90 % here).
    const cv::Mat lit = cv::imread(
        (clip / "truth" / "lit" / "pose_0000" / (r[1] + ".png")).string(), cv::IMREAD_GRAYSCALE);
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
}

TEST(MarkerSession, AMarkerStageWithoutAHandModelFailsTheSessionNamingIt) {
  const testing::TempDir tmp("handscan_nohand");
  DaemonConfig cfg;
  cfg.source = "marker_session_test";
  cfg.storage_root = tmp.path();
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
  const std::string refused = testing::startRefusal(s, testing::sessionSpec("nohand", 1, 5));
  EXPECT_FALSE(refused.empty()) << "expected a failure";
  EXPECT_NE(refused.find("pipeline.stages: markers"), std::string::npos) << refused;
  EXPECT_NE(refused.find("/nonexistent/rig.yaml"), std::string::npos) << refused;
  EXPECT_EQ(s.state(), SessionState::kFailed);
}

}  // namespace
}  // namespace handscan
