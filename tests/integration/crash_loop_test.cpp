// The crash loop (issue 24): handscand records the built-in sim rig (deploy/sim-rig.yaml, a
// rendered clip, 39 cameras, every frame kept), is killed with SIGKILL at a random moment and
// started again, HANDSCAN_CRASH_LOOPS times (3 by default; `make crash-loop` runs 100). The
// codec alternates: raw, lz4, raw, ...
//
// After each kill: every set the commit log (sets.jsonl) held as a whole line when the daemon
// died reads back with its 39 records, each byte-identical to the frame its camera served for
// that seq; the restart's repair marked the session `interrupted`; a second
// store::repairSession changes nothing (no set recovered, the log and the manifest not
// rewritten); the next session records and ends with exit status 0. The loop prints one line
// to quote (the kills recovered, the sets committed, recovered from the segments, left out).
//
// Kill moments are seeded (the seed is printed; HANDSCAN_CRASH_SEED=S replays its draws, while
// the daemon's own timing still varies): every fifth kill (the 3rd, 8th, ...) comes as soon as
// the session's store.json appears, before its first manifest; every fifth (the 2nd, 7th, ...)
// falls in the session's start, between 0.9 × the time its folder took to appear and the time its
// first set took in the latest of the other kills (0.5-1 s after the daemon's start here); the
// others 0-3 s after the first committed set, whose line the test sees by polling the log every 2
// ms. The log is read once the daemon has been reaped: what it holds then is what it held when it
// died.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/calibration.h"
#include "store/layout.h"
#include "store/reader.h"
#include "tests/support/run_command.h"
#include "tests/support/shared_inputs.h"
#include "tests/support/small_clip.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr size_t kCameras = 39;
constexpr int kClipPoses = 2;
// deploy/sim-rig.yaml's sim.poses: the cameras serve at most this many poses of the clip.
constexpr int kSimRigPoses = 4;
constexpr double kRateHz = 30;
constexpr int kLateKillMaxMs = 3000;  // after the first committed set
constexpr int kFirstSetTimeoutS = 60;

double freeGb(const fs::path& p) {
  struct statvfs v {};
  return ::statvfs(p.c_str(), &v) == 0 ? static_cast<double>(v.f_bavail) * v.f_frsize / 1e9 : 0;
}

std::string fileText(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

nlohmann::json readJson(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

uint64_t envNumber(const char* name, uint64_t otherwise) {
  const char* v = std::getenv(name);
  return v && *v ? std::strtoull(v, nullptr, 10) : otherwise;
}

// A uniform draw in [0, 1) that is the same for a seed on every standard library.
double unit(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

// A child that has exited (a zombie until it is waited for).
bool exited(pid_t pid) {
  const std::string stat = fileText("/proc/" + std::to_string(pid) + "/stat");
  const size_t paren = stat.rfind(')');
  return paren == std::string::npos || paren + 2 >= stat.size() || stat[paren + 2] == 'Z';
}

// The commit log as it was when the daemon died: its whole lines (a torn last line, cut by the
// kill mid-write, is not one), decoded.
struct CommittedLog {
  std::vector<store::SetLine> recorded;
  size_t dropped = 0;
  bool torn_tail = false;
  std::vector<std::string> unreadable;  // whole lines that do not decode
};

CommittedLog committedLog(const fs::path& log) {
  CommittedLog out;
  const std::string text = fileText(log);
  size_t begin = 0;
  for (size_t end; (end = text.find('\n', begin)) != std::string::npos; begin = end + 1) {
    const std::string line = text.substr(begin, end - begin);
    std::string why;
    if (auto l = store::decodeSetLine(line, &why)) {
      if (l->dropped.empty())
        out.recorded.push_back(std::move(*l));
      else
        ++out.dropped;
    } else {
      out.unreadable.push_back(line + " (" + why + ")");
    }
  }
  out.torn_tail = begin < text.size();
  return out;
}

// What the session folder held when the daemon died.
struct KilledSession {
  bool folder = false, store = false, manifest = false;
  std::string state;  // the manifest's, before the restart
  CommittedLog log;
};

// One clip for the suite (made once per ctest run: CrashLoopTest.Inputs), its frames in memory
// as the sim cameras serve them.
class CrashLoopTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing::emptyPidDir("handscan_crash_loop_test");
    const fs::path clip = testing::sharedSmallClip(inputs_, kClipPoses, 800, 600);
    const RigCalibration rig = loadRig(clip / "rig.yaml");
    for (int k = 0; k < std::min(kClipPoses, kSimRigPoses); ++k) {
      char pose[32];
      std::snprintf(pose, sizeof pose, "pose_%04d", k);
      for (const auto& cam : rig.cameras)
        served_[cam.name].push_back(cv::imread(
            (clip / "frames" / pose / (cam.name + ".png")).string(), cv::IMREAD_UNCHANGED));
    }
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static fs::path clip() { return inputs_.dir() / "clip"; }

  // The frame camera `name` served for trigger `seq`: the sim cameras cycle through the poses
  // they hold (SimFrameSource::frame: seq % poses; the clip has no unlit frames).
  static const cv::Mat& served(const std::string& name, uint64_t seq) {
    const auto& poses = served_.at(name);
    return poses[seq % poses.size()];
  }

  static std::vector<std::string> daemonArgs(const fs::path& data, const std::string& session,
                                             uint64_t frames, double rate, const char* codec) {
    return {HANDSCAND_PATH,
            "--config",
            std::string(HANDSCAN_SOURCE_DIR) + "/deploy/sim-rig.yaml",
            "--clip",
            clip().string(),
            "--data",
            data.string(),
            "--session",
            session,
            "--frames",
            std::to_string(frames),
            "--rate",
            std::to_string(rate),
            "--raw",
            "--codec",
            codec};
  }

  // Reads every camera of `set` and compares it with the frame served; failures are reported.
  // The frames that are identical.
  static size_t identicalFrames(const store::SessionReader& r, const store::SetLine& set) {
    size_t same = 0;
    store::StoredFrame f;
    for (const store::RecordRef& ref : set.records) {
      const std::string& name = r.layout().cameras.at(static_cast<size_t>(ref.camera));
      try {
        if (!r.read(set, static_cast<size_t>(ref.camera), &f)) {
          ADD_FAILURE() << "set " << set.seq << " camera " << name << ": no record";
          continue;
        }
      } catch (const std::exception& e) {
        ADD_FAILURE() << "set " << set.seq << " camera " << name << ": " << e.what();
        continue;
      }
      const cv::Mat& want = served(name, set.seq);
      const bool ok = f.pixels.size() == want.total() * want.elemSize() &&
                      std::memcmp(f.pixels.data(), want.data, f.pixels.size()) == 0;
      EXPECT_TRUE(ok) << "set " << set.seq << " camera " << name
                      << ": not the frame it served (pose " << set.seq % served_.at(name).size()
                      << ")";
      same += ok;
    }
    return same;
  }

  static fs::path dir_;
  static testing::SharedInputs inputs_;
  static std::map<std::string, std::vector<cv::Mat>> served_;  // camera → [pose]
};
fs::path CrashLoopTest::dir_;
testing::SharedInputs CrashLoopTest::inputs_("crash_loop_test");
std::map<std::string, std::vector<cv::Mat>> CrashLoopTest::served_;

// The fixture ctest runs first: the clip every other case reads is complete.
TEST_F(CrashLoopTest, Inputs) {
  EXPECT_TRUE(inputs_.complete());
  EXPECT_TRUE(fs::exists(clip() / "rig.yaml"));
}

TEST_F(CrashLoopTest, ADaemonKilledAtAnyMomentKeepsEveryCommittedSetAndTheNextSessionRunsClean) {
  // A kill 3 s after the first set at 30 Hz raw: ~120 sets of 39 × 800×600, 2.3 GB.
  if (freeGb(fs::temp_directory_path()) < 4) GTEST_SKIP() << "needs 4 GB free in /tmp";
  ASSERT_EQ(served_.size(), kCameras);
  const uint64_t loops = envNumber("HANDSCAN_CRASH_LOOPS", 3);
  const uint64_t seed = envNumber("HANDSCAN_CRASH_SEED", std::random_device{}());
  std::mt19937_64 rng(seed);
  std::printf("[          ] crash loop: %llu kills, seed %llu (HANDSCAN_CRASH_SEED=%llu replays)\n",
              static_cast<unsigned long long>(loops), static_cast<unsigned long long>(seed),
              static_cast<unsigned long long>(seed));
  std::fflush(stdout);

  const auto* result = ::testing::UnitTest::GetInstance()->current_test_info()->result();
  size_t recovered_kills = 0, committed = 0, identical_sets = 0, recovered = 0, incomplete = 0;
  size_t before_first_set = 0, before_store = 0, torn_tails = 0, dropped = 0;
  // From the latest kill after a first set: when its session folder appeared and its first set
  // was committed, from the daemon's start (the window of the early kills).
  double folder_ms = 600, first_set_ms = 900;
  const auto started = Clock::now();

  for (uint64_t i = 0; i < loops; ++i) {
    const int failures_before = result->total_part_count();
    const char* codec = i % 2 == 0 ? "raw" : "lz4";
    const bool early = i % 5 == 1;
    // Killed as its store opens, before the session's first manifest (0-2 ms later).
    const bool at_store = i % 5 == 2;
    const double u = unit(rng);
    std::ostringstream name;
    name << "kill " << i + 1 << "/" << loops << " (" << codec << ", seed " << seed << ")";
    SCOPED_TRACE(name.str());
    const fs::path data = dir_ / ("kill_" + std::to_string(i));
    const fs::path session = data / "sessions" / "killed";

    // Until killed (--frames 0): the kill, not the plan, ends it.
    testing::Child daemon(daemonArgs(data, "killed", 0, kRateHz, codec));
    const auto spawned = Clock::now();
    auto msSince = [](Clock::time_point t) {
      return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
    };
    std::string moment;
    if (at_store) {
      while (!fs::exists(session / "store.json") && msSince(spawned) < kFirstSetTimeoutS * 1e3 &&
             !exited(daemon.pid()))
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      char m[96];
      std::snprintf(m, sizeof m, "as its store opened (%.0f ms after start)", msSince(spawned));
      moment = m;
    } else if (early) {
      const double at = 0.9 * folder_ms + u * (first_set_ms - 0.9 * folder_ms);
      std::this_thread::sleep_until(spawned +
                                    std::chrono::microseconds(static_cast<int64_t>(at * 1e3)));
      char m[96];
      std::snprintf(m, sizeof m, "%.0f ms after start (session start window %.0f-%.0f ms)",
                    msSince(spawned), 0.9 * folder_ms, first_set_ms);
      moment = m;
    } else {
      double seen_folder = -1, first = -1;
      while (first < 0 && msSince(spawned) < kFirstSetTimeoutS * 1e3 && !exited(daemon.pid())) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        if (seen_folder < 0 && fs::exists(session)) seen_folder = msSince(spawned);
        if (fileText(session / "sets.jsonl").find('\n') != std::string::npos)
          first = msSince(spawned);
      }
      if (first < 0) {
        daemon.signal(SIGKILL);
        const testing::Printed p = daemon.wait();
        ADD_FAILURE() << "no set committed within " << kFirstSetTimeoutS
                      << " s of the daemon's start (exit " << p.status << ")\n"
                      << p.err;
        fs::remove_all(data);
        continue;
      }
      folder_ms = seen_folder >= 0 ? seen_folder : first;
      first_set_ms = first;
      const auto after = std::chrono::milliseconds(static_cast<int64_t>(u * kLateKillMaxMs));
      std::this_thread::sleep_for(after);
      char m[96];
      std::snprintf(m, sizeof m, "%lld ms after its first set (%.0f ms after start)",
                    static_cast<long long>(after.count()), msSince(spawned));
      moment = m;
    }
    daemon.signal(SIGKILL);
    const testing::Printed killed = daemon.wait();
    EXPECT_EQ(killed.status, 128 + SIGKILL) << "the daemon ended before its kill\n" << killed.err;

    // What it left, before anything touches it.
    KilledSession k;
    k.folder = fs::is_directory(session);
    k.store = fs::exists(session / "store.json");
    k.manifest = fs::exists(session / "manifest.json");
    if (k.manifest) k.state = readJson(session / "manifest.json").value("state", "");
    if (k.store) k.log = committedLog(session / "sets.jsonl");
    EXPECT_TRUE(k.log.unreadable.empty())
        << "whole lines that are not set lines: " << k.log.unreadable.front();
    if (k.manifest) {
      EXPECT_EQ(k.state, "running") << "died mid-session";
    }
    before_first_set += k.log.recorded.empty() && k.log.dropped == 0;
    before_store += !k.store;
    torn_tails += k.log.torn_tail;
    dropped += k.log.dropped;
    committed += k.log.recorded.size();

    // The next start repairs the killed session before its own, which must end cleanly.
    testing::Child next(daemonArgs(data, "next", 3, 10, codec));
    const testing::Printed n = next.wait(120);
    EXPECT_EQ(n.status, 0) << "the next session\n" << n.out << n.err;
    if (fs::exists(data / "sessions" / "next" / "manifest.json")) {
      EXPECT_EQ(readJson(data / "sessions" / "next" / "manifest.json").value("state", ""),
                "finished");
      const store::SessionReader r(data / "sessions" / "next");
      EXPECT_EQ(r.sets().size(), 3u) << "the next session's sets";
      for (const auto& set : r.sets()) {
        EXPECT_EQ(set.records.size(), kCameras) << "next session, set " << set.seq;
        identicalFrames(r, set);
      }
    } else {
      ADD_FAILURE() << "the next session left no manifest\n" << n.err;
    }

    size_t kill_recovered = 0, kill_incomplete = 0;
    if (k.store) {
      // Killed after the store was opened and before the session's first manifest
      // (Session::start), the session had none: the restart's repair writes one.
      const bool has_manifest = fs::exists(session / "manifest.json");
      EXPECT_TRUE(has_manifest) << "killed " << moment
                                << ": the restart left a session with a store and no "
                                   "manifest.json";
      nlohmann::json m;
      if (has_manifest) {
        m = readJson(session / "manifest.json");
        EXPECT_EQ(m.value("state", ""), "interrupted") << "after the restart's repair";
        EXPECT_TRUE(m.contains("repair")) << "the restart did not repair it";
      }
      if (m.contains("repair")) {
        kill_recovered = m["repair"].value("recovered", size_t{0});
        kill_incomplete = m["repair"].value("incomplete", size_t{0});
        EXPECT_EQ(m["repair"].value("committed", size_t{0}), k.log.recorded.size() + k.log.dropped)
            << "the repair's count of committed lines";
      }

      const store::SessionReader reader(session);
      EXPECT_TRUE(reader.problems().empty()) << reader.problems().front();
      std::map<uint64_t, const store::SetLine*> kept;
      for (const auto& set : reader.sets())
        kept[set.seq] = &set;
      for (const store::SetLine& c : k.log.recorded) {
        const auto it = kept.find(c.seq);
        if (it == kept.end()) {
          ADD_FAILURE() << "set " << c.seq << " was committed before the kill and is gone";
          continue;
        }
        EXPECT_EQ(it->second->records.size(), kCameras)
            << "set " << c.seq << " (" << c.outcome << " when committed)";
        EXPECT_FALSE(it->second->recovered) << "set " << c.seq << ": its committed line replaced";
        identical_sets += identicalFrames(reader, *it->second) == kCameras;
      }
      // The sets the repair added from the segments read back as well.
      for (const auto& set : reader.sets())
        if (set.recovered) {
          EXPECT_EQ(set.records.size(), kCameras) << "recovered set " << set.seq;
          identicalFrames(reader, set);
        }
      EXPECT_EQ(reader.sets().size(), k.log.recorded.size() + kill_recovered)
          << "the sets after repair: those committed and those recovered";

      // Repairing again changes nothing.
      const std::string log_before = fileText(session / "sets.jsonl");
      const std::string manifest_before = fileText(session / "manifest.json");
      const store::RepairReport again = store::repairSession(session);
      EXPECT_EQ(again.recovered, 0u);
      EXPECT_EQ(again.incomplete, kill_incomplete);
      EXPECT_FALSE(again.log_rewritten);
      EXPECT_TRUE(fileText(session / "sets.jsonl") == log_before)
          << "a second repair changed the log";
      EXPECT_TRUE(fileText(session / "manifest.json") == manifest_before)
          << "a second repair changed the manifest";
    }
    recovered += kill_recovered;
    incomplete += kill_incomplete;

    const bool ok = result->total_part_count() == failures_before;
    recovered_kills += ok;
    std::printf(
        "[          ] kill %llu/%llu %s, killed %s: %s%zu sets committed%s, %zu dropped, %zu "
        "recovered, %zu incomplete left out; %s\n",
        static_cast<unsigned long long>(i + 1), static_cast<unsigned long long>(loops), codec,
        moment.c_str(),
        !k.folder     ? "no session yet, "
        : !k.store    ? "no store yet, "
        : !k.manifest ? "no manifest yet, "
                      : "",
        k.log.recorded.size(), k.log.torn_tail ? " (+ a torn line)" : "", k.log.dropped,
        kill_recovered, kill_incomplete, ok ? "recovered" : "FAILED");
    std::fflush(stdout);
    fs::remove_all(data);
  }

  const double wall_s = std::chrono::duration<double>(Clock::now() - started).count();
  std::printf(
      "[          ] crash loop: %zu/%llu kills recovered; %zu sets committed before the kills, %s; "
      "%zu recovered from segments; %zu incomplete left out\n",
      recovered_kills, static_cast<unsigned long long>(loops), committed,
      identical_sets == committed
          ? "all read back identical"
          : (std::to_string(identical_sets) + " read back identical").c_str(),
      recovered, incomplete);
  std::printf(
      "[          ] crash loop: seed %llu; %zu kills before the first set (%zu before the store "
      "existed), %zu torn log lines, %zu sets dropped by the store before the kills; %.0f s\n",
      static_cast<unsigned long long>(seed), before_first_set, before_store, torn_tails, dropped,
      wall_s);
}

}  // namespace
}  // namespace handscan
