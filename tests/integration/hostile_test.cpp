// handscand tried as a hostile user and a hostile machine would (issue 21): bad names and
// configurations are refused with the field and the value, never by a crash; a recording that
// lost any frame set exits 1 and says how many and why; a stopped process skips the trigger
// deadlines it missed instead of firing them in a burst; SIGHUP never ends a session; a disk that
// fills up ends the session with its manifest final and its commit log whole.
//
// Each test runs the real daemon on synthetic sim cameras (no clip to render), so the suite
// takes seconds.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "store/layout.h"
#include "tests/support/csv.h"
#include "tests/support/run_command.h"
#include "tests/support/sim_session.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

nlohmann::json readJson(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

class HostileTest : public ::testing::Test {
 protected:
  // A rig of `cameras` synthetic sim cameras of w×h, storage under dir_/data, plus `extra` YAML.
  fs::path config(const std::string& extra, int cameras = 2, int w = 64, int h = 48,
                  const fs::path& data = {}) const {
    // (realtime: false unless `extra` has its own pipeline: tests share the machine)
    const bool pipeline = extra.find("pipeline:") != std::string::npos;
    std::string text = "storage: {root: " + (data.empty() ? dir_ / "data" : data).string() +
                       (pipeline ? "}\n" : "}\npipeline: {realtime: false}\n") +
                       "sim: {width: " + std::to_string(w) + ", height: " + std::to_string(h) +
                       "}\n" + extra + "\ncameras:\n";
    for (int c = 0; c < cameras; ++c)
      text += "  - {name: cam_" + std::to_string(c) + ", width: " + std::to_string(w) +
              ", height: " + std::to_string(h) + "}\n";
    const fs::path p = dir_ / ("config" + std::to_string(n_++) + ".yaml");
    std::ofstream(p) << text;
    return p;
  }
  // $HANDSCAND runs another build's daemon (an older one, to see these tests fail on it).
  static std::vector<std::string> daemon(const fs::path& cfg, std::vector<std::string> args) {
    const char* other = std::getenv("HANDSCAND");
    args.insert(args.begin(), {other && *other ? other : HANDSCAND_PATH, "--config", cfg.string()});
    return args;
  }
  static testing::Printed run(const fs::path& cfg, const std::vector<std::string>& args) {
    testing::Child c(daemon(cfg, args));
    return c.wait(60);
  }

  testing::TempDir tmp_{"handscan_hostile"};
  const fs::path& dir_ = tmp_.path();
  mutable int n_ = 0;
};

TEST_F(HostileTest, AnEmptySessionNameIsAUsageErrorNotTheService) {
  const auto p = run(config(""), {"--session", "", "--frames", "2", "--rate", "10"});
  EXPECT_EQ(p.status, 2) << p.err;
  EXPECT_THAT(p.err, HasSubstr("--session: letters, digits"));
}

TEST_F(HostileTest, ALongOrControlCharacterSessionNameIsRefusedAndEchoedShortAndEscaped) {
  const auto p =
      run(config(""), {"--session", std::string(300, 'a'), "--frames", "2", "--rate", "10"});
  EXPECT_EQ(p.status, 2) << p.err;
  EXPECT_THAT(p.err, HasSubstr("--session:"));
  EXPECT_THAT(p.err, HasSubstr("(300 bytes)"));
  EXPECT_THAT(p.err, Not(HasSubstr(std::string(100, 'a'))));
  const auto q =
      run(config(""), {"--session", "bad\x01\x1b[2Jname", "--frames", "2", "--rate", "10"});
  EXPECT_EQ(q.status, 2) << q.err;
  EXPECT_THAT(q.err, HasSubstr("bad\\x01\\x1b[2Jname"));
  EXPECT_FALSE(fs::exists(dir_ / "data" / "sessions")) << "nothing created";
}

TEST_F(HostileTest, ConfigurationsThatCrashedTheDaemonAreUsageErrorsNamingTheField) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"pipeline: {stages: [{a: 1}]}", "pipeline.stages[0]: expected a stage name"},
      {"? [1, 2]\n: 3", "a key must be a name"},
      {"pipeline: {ring: 4000000000}", "pipeline.ring: must be 2..65536 (got 4000000000)"},
      {"pipeline: {threads: -1}", "pipeline.threads: must be 1..256 (got -1)"},
  };
  for (const auto& [yaml, want] : cases) {
    const auto p = run(config(yaml), {"--session", "s", "--frames", "2", "--rate", "10"});
    EXPECT_EQ(p.status, 2) << yaml << "\n" << p.err;
    EXPECT_THAT(p.err, HasSubstr(want)) << yaml;
  }
}

TEST_F(HostileTest, AClipFrameOfTheWrongKindIsRefusedAtStartNamingTheFile) {
  // Pose 0 is Bayer (one channel); pose 1 of cam_1 is RGB, pose 2 of cam_0 is 16-bit.
  const fs::path clip = dir_ / "clip";
  for (int k = 0; k < 3; ++k)
    fs::create_directories(clip / "frames" / ("pose_000" + std::to_string(k)));
  const cv::Mat gray(48, 64, CV_8UC1, cv::Scalar(40)), rgb(48, 64, CV_8UC3, cv::Scalar(40, 40, 40)),
      deep(48, 64, CV_16UC1, cv::Scalar(4000));
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 2; ++c) {
      const cv::Mat& m = k == 1 && c == 1 ? rgb : k == 2 && c == 0 ? deep : gray;
      cv::imwrite((clip / "frames" / ("pose_000" + std::to_string(k)) /
                   ("cam_" + std::to_string(c) + ".png"))
                      .string(),
                  m);
    }
  const fs::path cfg = dir_ / "clip.yaml";
  std::ofstream(cfg) << "storage: {root: " << (dir_ / "data").string()
                     << "}\npipeline: {realtime: false}\nsim: {clip: " << clip.string()
                     << ", poses: 3}\ncameras:\n  - {name: cam_0, width: 64, height: 48}\n"
                     << "  - {name: cam_1, width: 64, height: 48}\n";
  const auto p = run(cfg, {"--session", "s", "--frames", "2", "--rate", "10", "--raw"});
  EXPECT_EQ(p.status, 2) << p.err;
  EXPECT_THAT(p.err, HasSubstr("pose_0001/cam_1.png: 3 channels, 8-bit where the clip's other "
                               "frames are BayerRG8"));
  // Without the RGB frame, the 16-bit one is named.
  cv::imwrite((clip / "frames" / "pose_0001" / "cam_1.png").string(), gray);
  const auto q = run(cfg, {"--session", "s", "--frames", "2", "--rate", "10", "--raw"});
  EXPECT_EQ(q.status, 2) << q.err;
  EXPECT_THAT(q.err, HasSubstr("pose_0002/cam_0.png: 1 channel, 16-bit"));
  // More poses asked for than the clip holds is said, not served short silently.
  cv::imwrite((clip / "frames" / "pose_0002" / "cam_0.png").string(), gray);
  std::ofstream(cfg) << "storage: {root: " << (dir_ / "data").string()
                     << "}\npipeline: {realtime: false}\nsim: {clip: " << clip.string()
                     << ", poses: 100000}\ncameras:\n  - {name: cam_0, width: 64, height: 48}\n"
                     << "  - {name: cam_1, width: 64, height: 48}\n";
  const auto r = run(cfg, {"--session", "s", "--frames", "2", "--rate", "10"});
  EXPECT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_THAT(r.err, HasSubstr("sim.poses: 100000 but the clip"));
  EXPECT_THAT(r.err, HasSubstr("has 3 poses: the cameras serve 3"));
}

TEST_F(HostileTest, AWireTriggerWithoutItsSocketFailsTheSessionAtStartSayingSo) {
  const fs::path sock = dir_ / "no-simrig.sock";
  const auto p = run(config("trigger: {driver: wire, socket: " + sock.string() + "}"),
                     {"--session", "s", "--frames", "10", "--rate", "50", "--raw"});
  EXPECT_EQ(p.status, 1) << p.out << p.err;
  EXPECT_THAT(p.err, HasSubstr("trigger.socket: " + sock.string()));
  EXPECT_THAT(p.out, Not(HasSubstr("10 of 10 sets")));
}

TEST_F(HostileTest, SetsWithFramesMissingMakeTheRecordingIncompleteWithTheCameraAndTheCause) {
  // cam_1 loses about a third of its frames on the wire.
  const fs::path cfg = dir_ / "drop.yaml";
  std::ofstream(cfg) << "storage: {root: " << (dir_ / "data").string()
                     << "}\npipeline: {realtime: false}\nsim: {width: 64, height: 48}\n"
                     << "cameras:\n  - {name: cam_0, width: 64, height: 48}\n"
                     << "  - {name: cam_1, width: 64, height: 48, faults: {drop: 0.3, seed: 7}}\n";
  // 20 Hz: a loaded machine holds its deadlines (half a period, 25 ms) here.
  const auto p = run(cfg, {"--session", "s", "--frames", "60", "--rate", "20", "--raw"});
  EXPECT_EQ(p.status, 1) << p.out << p.err;
  EXPECT_THAT(p.out, HasSubstr("THE RECORDING IS INCOMPLETE"));
  EXPECT_THAT(p.out, HasSubstr("frame sets partial"));
  EXPECT_THAT(p.out, HasSubstr("cam_1 missing from"));
  EXPECT_THAT(p.out, Not(HasSubstr("cam_0 missing")));
  const auto m = readJson(dir_ / "data" / "sessions" / "s" / "manifest.json");
  EXPECT_TRUE(m["incomplete"].get<bool>());
  ASSERT_FALSE(m["losses"].empty());
  bool partial = false;
  for (const auto& l : m["losses"])
    if (l["cause"] == "partial") {
      partial = true;
      EXPECT_EQ(l["sets"], m["frame_sets"]["partial"]);
    }
  EXPECT_TRUE(partial) << m["losses"].dump();
  // The same rig without the fault records everything and exits 0.
  const auto q = run(config(""), {"--session", "clean", "--frames", "60", "--rate", "20", "--raw"});
  EXPECT_EQ(q.status, 0) << q.out << q.err;
  EXPECT_THAT(q.out, Not(HasSubstr("INCOMPLETE")));
}

TEST_F(HostileTest, AStoppedDaemonSkipsTheTriggerDeadlinesItMissedInsteadOfFiringABurst) {
  // 50 Hz for 4 s; stopped for 1.5 s in the middle.
  testing::Child d(daemon(config(""), {"--session", "s", "--frames", "200", "--rate", "50"}));
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  d.signal(SIGSTOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  d.signal(SIGCONT);
  const auto p = d.wait();
  EXPECT_EQ(p.status, 1) << p.out << p.err;
  EXPECT_THAT(p.out, HasSubstr("trigger deadlines missed"));
  const fs::path s = dir_ / "data" / "sessions" / "s";
  const auto m = readJson(s / "manifest.json");
  const uint64_t missed = m["trigger"]["missed_deadlines"];
  EXPECT_GE(missed, 50u) << "1.5 s at 50 Hz is 75 deadlines";
  EXPECT_LE(missed, 100u);
  EXPECT_GE(m["trigger"]["longest_hold_ms"].get<double>(), 1000.0) << "held 1.5 s, seen as such";
  EXPECT_LE(m["trigger"]["longest_hold_ms"].get<double>(), 3000.0);
  EXPECT_EQ(m["trigger"]["pulses"], 200u) << "the plan's pulses all went out, later";
  // No two pulses closer than half a period (10 ms); before the fix ~75 came 8-35 us apart.
  std::vector<int64_t> t;
  for (const auto& r : testing::csvRows(s / "triggers.csv"))
    t.push_back(std::stoll(r[2]));
  std::sort(t.begin(), t.end());
  ASSERT_EQ(t.size(), 200u);
  int64_t closest = INT64_MAX;
  for (size_t i = 1; i < t.size(); ++i)
    closest = std::min(closest, t[i] - t[i - 1]);
  EXPECT_GE(closest, 9'000'000) << "closest pulses " << closest / 1000 << " us apart";
}

TEST_F(HostileTest, SighupNeverEndsAHeadlessSession) {
  testing::Child d(daemon(config(""), {"--session", "s", "--frames", "40", "--rate", "20"}));
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  d.signal(SIGHUP);
  const auto p = d.wait();
  EXPECT_EQ(p.status, 0) << p.out << p.err;
  EXPECT_THAT(p.out, HasSubstr("session s: finished"));
  EXPECT_THAT(p.out, HasSubstr("40 triggers"));
  EXPECT_THAT(p.err, HasSubstr("SIGHUP"));
}

// Every line of the commit log whole: a torn line followed by another would hide both.
void expectWholeLog(const fs::path& session) {
  std::ifstream f(session / "sets.jsonl", std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string all = ss.str();
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.back(), '\n') << "the log ends on a whole line";
  std::istringstream lines(all);
  std::string line;
  for (int n = 1; std::getline(lines, line); ++n) {
    std::string why;
    EXPECT_TRUE(store::decodeSetLine(line, &why)) << "line " << n << ": " << why << ": " << line;
  }
}

TEST_F(HostileTest, AFullDiskEndsEveryRecordingWithItsManifestFinalAndItsLogWhole) {
  const fs::path mnt = dir_ / "full";
  const testing::TmpfsMount tmpfs(mnt, "24m");
  if (!tmpfs.mounted()) GTEST_SKIP() << "needs root to mount a small tmpfs";
  // 4 × 640×480 at 100 Hz: 123 MB/s, the disk is full within a second (raw) or a few (lz4).
  const fs::path cfg = config("", 4, 640, 480, mnt);
  int k = 0;
  for (const char* codec : {"raw", "lz4", "raw", "lz4"}) {
    const std::string name = std::string("full") + std::to_string(k++);
    const auto p =
        run(cfg, {"--session", name, "--frames", "0", "--rate", "100", "--raw", "--codec", codec});
    SCOPED_TRACE(name + " " + codec);
    EXPECT_EQ(p.status, 1) << "exit 1, not a crash\n" << p.out << p.err;
    EXPECT_THAT(p.out, HasSubstr("session " + name + ": failed: storage"));
    EXPECT_THAT(p.out, HasSubstr("THE RECORDING IS INCOMPLETE"));
    const fs::path s = mnt / "sessions" / name;
    EXPECT_FALSE(fs::exists(s / "manifest.json.tmp"));
    const auto m = readJson(s / "manifest.json");
    EXPECT_EQ(m["state"], "failed");
    EXPECT_THAT(m["error"].get<std::string>(), HasSubstr("storage root"));
    EXPECT_TRUE(m["incomplete"].get<bool>());
    expectWholeLog(s);
    // The next session on this disk finds nothing to repair: the last one was final.
    fs::remove_all(s / "frames");
  }
}

}  // namespace
}  // namespace handscan
