// Recording on the simulated rig, end to end: every frame set reaches the store whatever the
// live stages do and reads back identical to the frame the camera served; a daemon killed with
// SIGKILL mid-session is repaired at its next start; a store whose disk cannot keep up drops
// whole sets, each counted with its cause, and the daemon says the recording is incomplete.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "simulator/clip.h"
#include "store/reader.h"
#include "tests/support/csv.h"
#include "tests/support/shared_inputs.h"
#include "tests/support/sim_session.h"
#include "tests/support/small_clip.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<std::string>> csv(const fs::path& p) {
  return testing::csvRows(p);
}

nlohmann::json readJson(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

double freeGb(const fs::path& p) {
  struct statvfs v {};
  return ::statvfs(p.c_str(), &v) == 0 ? static_cast<double>(v.f_bavail) * v.f_frsize / 1e9 : 0;
}

// One 2-pose 800×600 clip for the whole suite (made once per ctest run: RecordTest.Inputs), and
// its frames in memory for comparisons; what a test writes goes under its own `dir_`.
class RecordTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing::emptyPidDir("handscan_record_test");
    const fs::path clip = testing::sharedSmallClip(inputs_, 2, 800, 600);
    const RigCalibration rig = loadRig(clip / "rig.yaml");
    for (int k = 0; k < 2; ++k) {
      char pose[32];
      std::snprintf(pose, sizeof pose, "pose_%04d", k);
      frames_.emplace_back();
      for (const auto& cam : rig.cameras)
        frames_.back().push_back(cv::imread((clip / "frames" / pose / (cam.name + ".png")).string(),
                                            cv::IMREAD_UNCHANGED));
    }
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static fs::path clip() { return inputs_.dir() / "clip"; }

  // Every recorded set complete, every frame the clip frame its camera served (pose seq % 2).
  static size_t expectIdentical(const store::SessionReader& r) {
    size_t frames = 0;
    store::StoredFrame f;
    for (const auto& set : r.sets()) {
      EXPECT_EQ(set.records.size(), 39u) << "set " << set.seq;
      for (size_t c = 0; c < 39; ++c) {
        if (!r.read(set, c, &f)) continue;
        const cv::Mat& want = frames_[set.seq % 2][c];
        const bool same = f.pixels.size() == want.total() * want.elemSize() &&
                          std::memcmp(f.pixels.data(), want.data, f.pixels.size()) == 0;
        EXPECT_TRUE(same) << "set " << set.seq << " camera " << c;
        frames += same;
      }
    }
    return frames;
  }

  static fs::path dir_;
  static testing::SharedInputs inputs_;
  static std::vector<std::vector<cv::Mat>> frames_;  // [pose][camera]
};
fs::path RecordTest::dir_;
testing::SharedInputs RecordTest::inputs_("record_test");
std::vector<std::vector<cv::Mat>> RecordTest::frames_;

// The fixture ctest runs first: the clip every other case reads is complete.
TEST_F(RecordTest, Inputs) {
  EXPECT_TRUE(inputs_.complete());
  EXPECT_TRUE(fs::exists(clip() / "rig.yaml"));
}

TEST_F(RecordTest, EverySetIsRecordedIdenticalWhileTheStagesTakeWhatTheyCan) {
  // 300 sets (10 s at 30 Hz, more than the stages keep up with) × 39 × 800×600 is 5.6 GB on disk.
  constexpr uint64_t kSets = 300;
  if (freeGb(fs::temp_directory_path()) < 8) GTEST_SKIP() << "needs 8 GB free in /tmp";
  DaemonConfig cfg = testing::simClipConfig(clip(), dir_ / "data", 2);
  cfg.stages = {"frame-stats", "markers", "oneshot"};
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  ASSERT_TRUE(testing::runToLastTrigger(s, testing::rawFramesSpec("all", kSets, 30), 60000));
  const SessionCounts c = s.counts();
  EXPECT_EQ(s.state(), SessionState::kFinished) << s.error();
  EXPECT_EQ(c.pulses, kSets);
  EXPECT_EQ(c.complete, kSets);
  EXPECT_EQ(c.recorded, kSets) << "every set recorded, whatever the stages did";
  EXPECT_EQ(c.store_dropped, 0u);
  const uint64_t processed = c.complete + c.partial - c.skipped;
  EXPECT_GT(processed, 0u);
  std::printf("[          ] %llu sets recorded; the live stages processed %llu and skipped %llu\n",
              static_cast<unsigned long long>(kSets), static_cast<unsigned long long>(processed),
              static_cast<unsigned long long>(c.skipped));

  // framesets.csv says of each set that it is recorded and whether it was processed.
  const auto rows = csv(s.dir() / "framesets.csv");
  ASSERT_EQ(rows.size(), kSets);
  uint64_t processed_rows = 0;
  for (const auto& r : rows) {
    EXPECT_EQ(r[4], "1") << "set " << r[0] << " recorded";
    processed_rows += r[6] == "1";
  }
  EXPECT_EQ(processed_rows, processed);
  const auto m = readJson(s.dir() / "manifest.json");
  EXPECT_EQ(m["store"]["sets_recorded"], kSets);
  EXPECT_EQ(m["frame_sets"]["processed"], processed);
  EXPECT_EQ(m["config"]["copy"], "config.yaml");

  const store::SessionReader reader(s.dir());
  EXPECT_TRUE(reader.problems().empty());
  ASSERT_EQ(reader.sets().size(), kSets);
  EXPECT_EQ(expectIdentical(reader), kSets * 39);
  fs::remove_all(s.dir());
}

// Runs handscand; returns its exit status, its stdout in `out`.
int runDaemon(const std::vector<std::string>& args, std::string* out, pid_t* background = nullptr) {
  const fs::path log =
      fs::temp_directory_path() / ("handscand_out_" + std::to_string(::getpid()) + "_" +
                                   std::to_string(reinterpret_cast<uintptr_t>(out)));
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    std::vector<char*> argv = {const_cast<char*>(HANDSCAND_PATH)};
    for (const auto& a : args)
      argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(HANDSCAND_PATH, argv.data());
    ::_exit(127);
  }
  if (background) {
    *background = pid;
    return 0;
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  std::ifstream f(log);
  std::stringstream ss;
  ss << f.rdbuf();
  if (out) *out = ss.str();
  fs::remove(log);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST_F(RecordTest, ADaemonKilledMidSessionIsRepairedAtItsNextStartAndLosesNoCommittedSet) {
  if (freeGb(fs::temp_directory_path()) < 8) GTEST_SKIP() << "needs 8 GB free in /tmp";
  const fs::path data = dir_ / "kill";
  const std::string config = std::string(HANDSCAN_SOURCE_DIR) + "/deploy/sim-rig.yaml";
  pid_t pid = 0;
  // 300 sets (10 s at 30 Hz, five times the 2 s the 60 below take): the daemon refuses a session
  // the disk cannot hold, and 300 raw sets need 5.7 GB, within the 8 GB asked for above (900
  // needed 17 GB, and were refused on a disk with 16.6 GB free).
  runDaemon({"--config", config, "--clip", clip().string(), "--data", data.string(), "--session",
             "killed", "--frames", "300", "--rate", "30", "--raw"},
            nullptr, &pid);
  const fs::path session = data / "sessions" / "killed";
  // Kill it once it has committed a good number of sets.
  size_t lines = 0;
  for (int i = 0; i < 600 && lines < 60; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    std::ifstream f(session / "sets.jsonl");
    lines = static_cast<size_t>(
        std::count(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>(), '\n'));
  }
  ASSERT_GE(lines, 60u) << "the daemon did not record";
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(readJson(session / "manifest.json")["state"], "running") << "died mid-session";

  // The next start repairs it before anything else.
  std::string out;
  EXPECT_EQ(runDaemon({"--config", config, "--clip", clip().string(), "--data", data.string(),
                       "--session", "next", "--frames", "2", "--rate", "10"},
                      &out),
            0)
      << out;
  const auto m = readJson(session / "manifest.json");
  EXPECT_EQ(m["state"], "interrupted");
  ASSERT_TRUE(m.contains("repair"));
  const store::SessionReader reader(session);
  EXPECT_GE(reader.sets().size(), lines) << "every committed set kept";
  EXPECT_EQ(expectIdentical(reader), reader.sets().size() * 39);
  std::printf(
      "[          ] killed after %zu committed sets; %zu read back identical, %d recovered "
      "from the segments, %d incomplete left out\n",
      lines, reader.sets().size(), m["repair"]["recovered"].get<int>(),
      m["repair"]["incomplete"].get<int>());
  // Repairing again changes nothing.
  const store::RepairReport again = store::repairSession(session);
  EXPECT_EQ(again.recovered, 0u);
  EXPECT_FALSE(again.log_rewritten);
  fs::remove_all(data);
}

TEST_F(RecordTest, ADiskThatFallsBehindDropsWholeSetsCountedWithTheirCause) {
  if (freeGb(fs::temp_directory_path()) < 8) GTEST_SKIP() << "needs 8 GB free in /tmp";
  const fs::path data = dir_ / "behind";
  fs::create_directories(data);
  // 39 × 800×600 at 60 Hz is 1.1 GB/s, and a 16 MB budget holds less than one set: the store
  // must drop, whole sets only.
  const fs::path config = data / "rig.yaml";
  std::ofstream(config) << "storage: {root: " << data.string() << "}\n"
                        << "sim: {clip: " << clip().string() << ", poses: 2, link: none}\n"
                        << "trigger: {driver: sim}\n"
                        << "pipeline: {stages: [frame-stats]}\n"
                        << "store: {budget_mb: 16}\n"
                        << "cameras: {from_clip: true, driver: sim, pixel_format: BayerRG8}\n";
  std::string out;
  const int status = runDaemon({"--config", config.string(), "--session", "behind", "--frames",
                                "240", "--rate", "60", "--raw"},
                               &out);
  const fs::path session = data / "sessions" / "behind";
  const auto m = readJson(session / "manifest.json");
  const uint64_t pulses = m["trigger"]["pulses"];
  const uint64_t recorded = m["store"]["sets_recorded"], dropped = m["store"]["sets_dropped"];
  EXPECT_EQ(pulses, 240u);
  EXPECT_EQ(recorded + dropped, pulses) << "every trigger recorded or counted as dropped";
  EXPECT_EQ(m["store"]["dropped_by_cause"]["store_backlog"], dropped);
  const store::SessionReader reader(session);
  EXPECT_EQ(reader.sets().size(), recorded);
  EXPECT_EQ(reader.dropped().size(), dropped);
  EXPECT_EQ(expectIdentical(reader), recorded * 39) << "recorded sets are whole";
  size_t csv_dropped = 0;
  for (const auto& r : csv(session / "framesets.csv")) {
    if (r[4] == "1") continue;
    ++csv_dropped;
    EXPECT_EQ(r[5], "store_backlog") << "set " << r[0];
  }
  EXPECT_EQ(csv_dropped, dropped);
  // The daemon's own verdict: exit status 1 and a plain sentence when anything is missing (a
  // set the store dropped, or one a loaded machine left partial).
  const uint64_t partial = m["frame_sets"]["partial"], missed = m["trigger"]["missed_deadlines"];
  const bool whole = dropped == 0 && partial == 0 && missed == 0;
  EXPECT_EQ(status, whole ? 0 : 1) << out;
  EXPECT_EQ(out.find("THE RECORDING IS INCOMPLETE") != std::string::npos, !whole) << out;
  EXPECT_EQ(m["incomplete"].get<bool>(), !whole);
  std::printf("[          ] 240 triggers at 60 Hz, 16 MB budget: %llu recorded, %llu dropped\n",
              static_cast<unsigned long long>(recorded), static_cast<unsigned long long>(dropped));
  fs::remove_all(data);
}

TEST_F(RecordTest, AFullDiskStopsTheSessionWithAStatusThatNamesTheRootAndKeepsWhatItWrote) {
  const fs::path mnt = dir_ / "full";
  // 100 MB: five sets of 39 × 800×600, and the session's tables.
  const testing::TmpfsMount tmpfs(mnt, "100m");
  if (!tmpfs.mounted()) GTEST_SKIP() << "needs root to mount a small tmpfs";
  DaemonConfig cfg = testing::simClipConfig(clip(), mnt, 2);
  {
    auto rig = buildRig(cfg);
    Session s(cfg, rig.get());
    // 0 frames: until stopped, so the check before the start cannot refuse it.
    s.start(testing::rawFramesSpec("full", 0, 10));
    const int64_t until = monotonicNowNs() + 20000000000;
    while (!s.waitTriggers(100) && monotonicNowNs() < until) {
    }
    s.stop();
    EXPECT_EQ(s.state(), SessionState::kFailed);
    EXPECT_NE(s.error().find("storage root " + (mnt / "sessions" / "full").string()),
              std::string::npos)
        << s.error();
    EXPECT_NE(s.error().find("full"), std::string::npos) << s.error();
    const SessionCounts c = s.counts();
    EXPECT_GE(c.recorded, 3u);
    EXPECT_EQ(c.recorded + c.store_dropped, c.pulses) << "every trigger recorded or counted";
    const auto m = readJson(s.dir() / "manifest.json");
    EXPECT_EQ(m["state"], "failed");
    EXPECT_NE(m["error"].get<std::string>().find("storage root"), std::string::npos);
    const store::SessionReader reader(s.dir());
    EXPECT_EQ(reader.sets().size(), c.recorded);
    EXPECT_EQ(expectIdentical(reader), c.recorded * 39) << "what was written stays readable";
  }
}

TEST_F(RecordTest, ASessionTheDiskCannotHoldIsRefusedBeforeItStartsAndLeavesNothing) {
  const fs::path mnt = dir_ / "small";
  const testing::TmpfsMount tmpfs(mnt, "50m");
  if (!tmpfs.mounted()) GTEST_SKIP() << "needs root to mount a small tmpfs";
  DaemonConfig cfg = testing::simClipConfig(clip(), mnt, 2);
  {
    auto rig = buildRig(cfg);
    Session s(cfg, rig.get());
    // 100 × 39 × 483,328 bytes (800×600 records, padded to 4 KiB).
    const std::string refused =
        testing::startRefusal(s, testing::rawFramesSpec("toolong", 100, 10));
    EXPECT_FALSE(refused.empty()) << "a session that cannot fit started";
    EXPECT_NE(refused.find("root " + mnt.string() + " has 0.05 GB free; 100 sets need 1.88 GB"),
              std::string::npos)
        << refused;
    EXPECT_FALSE(fs::exists(mnt / "sessions" / "toolong")) << "a refused session leaves nothing";
  }
}

}  // namespace
}  // namespace handscan
