// The live data path on 39 in-process simulated cameras: real threads, real timing, real files.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "daemon/daemon_config.h"
#include "daemon/rig_factory.h"
#include "daemon/session.h"
#include "tests/support/sim_session.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;

// Under ThreadSanitizer everything runs 5-15x slower: the rate tests run at a quarter of the
// rate and a third of the frames (200 sets of 39 frames still take every path of the pipeline
// many times over; the 600 of the Release build took TSan 2 minutes; docs/capture.md, "Thread
// sanitizer").
#if defined(__SANITIZE_THREAD__)
constexpr double kRateScale = 0.25;
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
constexpr double kRateScale = 0.25;
#else
constexpr double kRateScale = 1.0;
#endif
#else
constexpr double kRateScale = 1.0;
#endif
constexpr double kRate = 60 * kRateScale;
constexpr uint64_t kFrames = kRateScale < 1 ? 200 : 600;
// The tests of what a fault does count it set by set: 200 sets (3.3 s at 60 Hz) hold about 80
// dropped frames of 1 % and a loss of 33 sets.
constexpr uint64_t kFaultFrames = 200;

DaemonConfig simRig(int cameras, const fs::path& storage) {
  DaemonConfig c;
  c.source = "capture_test";
  c.storage_root = storage;
  c.sim_width = 640;
  c.sim_height = 480;
  c.sim_link = SimLink::kGigE;
  c.realtime = true;
  for (int i = 0; i < cameras; ++i) {
    CameraEntry e;
    e.config.name = "cam_" + std::string(i < 10 ? "0" : "") + std::to_string(i);
    e.config.id = "SIM" + std::to_string(i);
    e.config.width = 640;
    e.config.height = 480;
    e.faults.seed = 100 + static_cast<uint64_t>(i);
    c.cameras.push_back(e);
  }
  return c;
}

struct CaptureRun {
  std::unique_ptr<RigDevices> rig;
  std::unique_ptr<Session> session;
  std::vector<std::shared_ptr<const FrameSetResult>> results;
};

class Capture : public ::testing::Test {
 protected:
  // Runs `frames` triggers at `rate` Hz and collects every result from the bus.
  CaptureRun run(DaemonConfig cfg, const std::string& name, uint64_t frames, double rate) {
    CaptureRun r;
    r.rig = buildRig(cfg);
    r.session = std::make_unique<Session>(cfg, r.rig.get());
    const SessionSpec spec = testing::sessionSpec(name, frames, rate);
    auto sub = r.session->bus().subscribe(100000);
    r.session->start(spec);
    EXPECT_TRUE(r.session->waitTriggers(static_cast<int64_t>(frames / rate * 1000) + 5000));
    r.session->stop();
    std::shared_ptr<const FrameSetResult> res;
    while (sub->pop(&res, std::chrono::milliseconds(0)))
      r.results.push_back(res);
    return r;
  }
  testing::TempDir tmp_{"handscan_capture"};
  const fs::path& storage_ = tmp_.path();
};

TEST_F(Capture, ThirtyNineCamerasAtSixtyHertzForTenSecondsLoseNothing) {
  DaemonConfig cfg = simRig(39, storage_);
  // Nothing may be lost: under ThreadSanitizer a frame can come later than the 200 ms a set
  // waits for it (a partial set that is the sanitizer's, not the pipeline's), so it waits the
  // same factor longer as the rate is lower.
  cfg.set_timeout_ms = static_cast<int>(cfg.set_timeout_ms / kRateScale);
  CaptureRun r = run(cfg, "clean", kFrames, kRate);
  ASSERT_EQ(r.results.size(), kFrames);
  for (size_t i = 0; i < r.results.size(); ++i) {
    EXPECT_EQ(r.results[i]->seq, i) << "results leave in trigger order";
    EXPECT_EQ(r.results[i]->outcome, SetOutcome::kComplete) << "set " << i;
  }
  const SessionCounts c = r.session->counts();
  EXPECT_EQ(c.complete, kFrames);
  EXPECT_EQ(c.partial + c.skipped, 0u);
  for (const auto& cam : r.rig->cameras) {
    EXPECT_EQ(cam->counters().underruns.load(), 0u);
    EXPECT_EQ(cam->counters().dropped.load(), 0u);
  }
  // The session folder: manifest, trigger log and one status line per set.
  const auto m = nlohmann::json::parse(std::ifstream(r.session->dir() / "manifest.json"));
  EXPECT_EQ(m["state"], "finished");
  EXPECT_EQ(m["frame_sets"]["complete"], kFrames);
  EXPECT_EQ(m["cameras"].size(), 39u);
  EXPECT_EQ(m["cameras"][7]["frames_received"], kFrames);
  EXPECT_EQ(m["cameras"][7]["pulses_sent"], kFrames);
  std::ifstream sets(r.session->dir() / "framesets.csv");
  std::string line;
  uint64_t lines = 0;
  std::getline(sets, line);  // the header
  while (std::getline(sets, line))
    ++lines;
  EXPECT_EQ(lines, kFrames);
}

TEST_F(Capture, PartialSetsAreExactlyTheInjectedFrameLosses) {
  DaemonConfig cfg = simRig(39, storage_);
  for (auto& e : cfg.cameras)
    e.faults.drop_probability = 0.01;
  CaptureRun r = run(cfg, "lossy", kFaultFrames, kRate);
  std::set<uint64_t> injected;
  uint64_t drops = 0;
  for (const auto& cam : r.rig->cameras) {
    const auto& sim = dynamic_cast<const SimCamera&>(*cam);
    injected.insert(sim.droppedSeqs().begin(), sim.droppedSeqs().end());
    drops += sim.injected().injected_drops;
  }
  ASSERT_GT(drops, kFaultFrames / 6) << "1% of " << 39 * kFaultFrames << " frames";
  std::set<uint64_t> partial;
  size_t missing_frames = 0;
  for (const auto& res : r.results) {
    if (res->outcome == SetOutcome::kPartial) partial.insert(res->seq);
    for (bool m : res->missing)
      missing_frames += m;
  }
  EXPECT_EQ(partial, injected);
  EXPECT_EQ(missing_frames, drops);
  EXPECT_EQ(r.session->counts().skipped, 0u);
  EXPECT_EQ(r.session->assembler()->counters().frames_orphan.load(), 0u);
}

TEST_F(Capture, ADisconnectedCameraGoesLostAndComesBack) {
  DaemonConfig cfg = simRig(39, storage_);
  // Sets 66 to 99 of 200.
  const int64_t lost_from = kFaultFrames / 3, lost_until = kFaultFrames / 2;
  cfg.cameras[5].faults.lost_from = lost_from;
  cfg.cameras[5].faults.lost_until = lost_until;
  CaptureRun r = run(cfg, "disconnect", kFaultFrames, kRate);
  ASSERT_EQ(r.results.size(), kFaultFrames);
  for (const auto& res : r.results) {
    const bool gone =
        static_cast<int64_t>(res->seq) >= lost_from && static_cast<int64_t>(res->seq) < lost_until;
    EXPECT_EQ(res->outcome, gone ? SetOutcome::kPartial : SetOutcome::kComplete)
        << "set " << res->seq;
    EXPECT_EQ(res->missing[5], gone) << "set " << res->seq;
  }
  EXPECT_EQ(r.rig->cameras[5]->counters().reconnects.load(), 1u);
  EXPECT_EQ(r.rig->cameras[5]->state(), CameraState::kOpen) << "stopped cleanly after coming back";
}

TEST_F(Capture, ALowIrregularRateIsNormal) {
  // An armed session with no trigger for a while, then single manual triggers.
  DaemonConfig cfg = simRig(4, storage_);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  SessionSpec spec;
  spec.name = "manual";
  auto sub = s.bus().subscribe(16);
  s.start(spec);
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  for (int i = 0; i < 3; ++i) {
    s.trigger();
    std::this_thread::sleep_for(std::chrono::milliseconds(150 + 100 * i));
  }
  s.stop();
  EXPECT_EQ(s.state(), SessionState::kFinished);
  const SessionCounts c = s.counts();
  EXPECT_EQ(c.pulses, 3u);
  EXPECT_EQ(c.complete, 3u);
}

TEST_F(Capture, ASessionNeverOverwritesAnother) {
  DaemonConfig cfg = simRig(2, storage_);
  run(cfg, "same", 5, 50);
  auto rig = buildRig(cfg);
  Session s(cfg, rig.get());
  EXPECT_THROW(s.start(testing::sessionSpec("same", 5, 50)), SessionError);
  EXPECT_EQ(s.state(), SessionState::kFailed);
  const auto m =
      nlohmann::json::parse(std::ifstream(storage_ / "sessions" / "same" / "manifest.json"));
  EXPECT_EQ(m["frame_sets"]["complete"], 5) << "the first session's record is untouched";
}

}  // namespace
}  // namespace handscan
