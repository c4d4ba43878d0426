#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>

#include "daemon/daemon_config.h"
#include "daemon/frame_set_assembler.h"
#include "daemon/processing_graph.h"
#include "daemon/result_bus.h"
#include "daemon/stages.h"
#include "tests/support/error_of.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(BufferPool, LendsEachBufferOnceAndTakesItBackFromTheLastBorrower) {
  BufferPool pool(3, 64);
  int returned = 0;
  pool.setReleaseHook([&](PooledBuffer&) { ++returned; });
  BufferRef a = pool.acquire(), b = pool.acquire(), c = pool.acquire();
  ASSERT_TRUE(a && b && c);
  EXPECT_FALSE(pool.acquire()) << "all three are borrowed: an underrun, not an allocation";
  BufferRef a2 = a;  // shared
  a.reset();
  EXPECT_EQ(returned, 0);
  EXPECT_FALSE(pool.acquire());
  a2.reset();
  EXPECT_EQ(returned, 1);
  BufferRef d = pool.acquire();
  EXPECT_TRUE(d);
  EXPECT_EQ(pool.inUse(), 3u);
}

TEST(ResultBus, ASlowSubscriberLosesItsOldestResultsAndCountsThem) {
  ResultBus bus;
  auto slow = bus.subscribe(3), fast = bus.subscribe(100);
  for (uint64_t i = 0; i < 5; ++i) {
    auto r = std::make_shared<FrameSetResult>();
    r->seq = i;
    bus.publish(r);
  }
  ResultPtr got;
  std::vector<uint64_t> seen;
  while (slow->pop(&got, std::chrono::milliseconds(0)))
    seen.push_back(got->seq);
  EXPECT_EQ(seen, (std::vector<uint64_t>{2, 3, 4}));
  EXPECT_EQ(slow->dropped(), 2u);
  EXPECT_EQ(fast->dropped(), 0u);
}

TEST(FrameStats, CountsGreenDotsOfABayerImageAndItsMeanLevel) {
  cv::Mat img(480, 640, CV_8UC1, cv::Scalar(10));
  const std::vector<cv::Point> centres = {{50, 40}, {300, 200}, {600, 450}, {320, 60}, {100, 400}};
  for (const auto& c : centres)
    cv::circle(img, c, 5, cv::Scalar(220), cv::FILLED);
  BufferPool pool(1, 0);
  BufferRef b = pool.acquire();
  b.get()->data = img.data;
  b.get()->width = 640;
  b.get()->height = 480;
  b.get()->format = PixelFormat::kBayerRG8;
  const FrameStats s = computeFrameStats(*b.get());
  EXPECT_EQ(s.green_dots, 5);
  EXPECT_NEAR(s.mean_level, cv::mean(img)[0], 1.0);
}

// The assembler's matching, driven by hand: wrapping 16-bit frame ids, a lost first frame,
// irregular trigger intervals, a frame from before the first pulse.
TEST(FrameSetAssembler, MatchesFramesByCameraClockThroughWrapAndLoss) {
  constexpr int kCams = 2;
  std::vector<CameraCounters> counters(kCams);
  std::vector<CameraCounters*> ptrs = {&counters[0], &counters[1]};
  AssemblerOptions o;
  o.cameras = kCams;
  o.expected_latency_ns = {5'000'000, 5'000'000};
  BufferPool pool(64, 16);  // outlives every frame below
  std::vector<FrameSet> sets;
  FrameSetAssembler a(
      o, [&](FrameSet&& s) { sets.push_back(std::move(s)); }, ptrs.data());
  const int64_t t0 = monotonicNowNs() - 10'000'000'000;  // in the past: deadlines are long gone
  const std::vector<int64_t> gaps = {0, 40, 7, 100, 13, 61, 9, 30};  // ms: irregular
  std::vector<int64_t> times;
  int64_t t = t0;
  for (int64_t g : gaps)
    times.push_back(t += g * 1'000'000);
  auto frame = [&](int cam, uint64_t id, size_t k, int64_t extra) {
    FrameRef f;
    f.camera = cam;
    f.frame_id = id;
    f.camera_timestamp_ns = times[k] + 777'000'000 * (cam + 1);  // unrelated camera epochs
    f.host_timestamp_ns = times[k] + 5'200'000 + extra;
    f.buffer = pool.acquire();
    a.onFrame(std::move(f));
  };
  FrameRef early;  // completes before the first pulse: not kept
  early.camera = 0;
  early.host_timestamp_ns = t0 - 1'000'000;
  early.buffer = pool.acquire();
  for (size_t k = 0; k < times.size(); ++k)
    a.onTrigger({k, times[k], times[k], false});
  a.onFrame(std::move(early));
  // Camera 0: all frames, ids wrapping past 65535 → 1. Camera 1: first frame lost.
  uint64_t id = 65532;
  for (size_t k = 0; k < times.size(); ++k) {
    frame(0, id, k, static_cast<int64_t>(k % 3) * 1'500'000);  // jittery arrival
    id = id >= 65535 ? 1 : id + 1;
    if (k > 0) frame(1, 100 + k, k, 0);
  }
  a.poll();
  ASSERT_EQ(sets.size(), times.size());
  for (size_t k = 0; k < sets.size(); ++k) {
    EXPECT_EQ(sets[k].seq, k);
    EXPECT_FALSE(sets[k].missing[0]) << k;
    EXPECT_EQ(sets[k].missing[1], k == 0) << k;
    if (!sets[k].missing[0]) {
      EXPECT_EQ(sets[k].frames[0].trigger_seq, k);
    }
  }
  EXPECT_EQ(a.counters().frames_before_start.load(), 1u);
  EXPECT_EQ(a.counters().frames_orphan.load(), 0u);
}

// How a GigE session starts: the session's very first frame answers the second pulse (the
// camera lost its first frame), and another camera's first two frames come late in one burst
// (its stream held them behind an incomplete frame). Both must land on their own pulses.
TEST(FrameSetAssembler, PlacesLostAndLateFirstFramesOnTheirOwnPulses) {
  constexpr int kCams = 3;
  constexpr int64_t kPeriod = 50'000'000, kLatency = 5'000'000;
  std::vector<CameraCounters> counters(kCams);
  std::vector<CameraCounters*> ptrs = {&counters[0], &counters[1], &counters[2]};
  AssemblerOptions o;
  o.cameras = kCams;
  o.expected_latency_ns.assign(kCams, kLatency);
  BufferPool pool(64, 16);
  std::vector<FrameSet> sets;
  FrameSetAssembler a(
      o, [&](FrameSet&& s) { sets.push_back(std::move(s)); }, ptrs.data());
  const int64_t t0 = monotonicNowNs() - 10'000'000'000;
  constexpr size_t kPulses = 5;
  for (size_t k = 0; k < kPulses; ++k)
    a.onTrigger(
        {k, t0 + static_cast<int64_t>(k) * kPeriod, t0 + static_cast<int64_t>(k) * kPeriod, false});
  auto frame = [&](int cam, size_t k, int64_t delivered) {
    FrameRef f;
    f.camera = cam;
    f.frame_id = k;
    const int64_t complete = t0 + static_cast<int64_t>(k) * kPeriod + kLatency;
    f.camera_timestamp_ns = complete - 3'000'000'000LL * (cam + 1);  // its own epoch
    f.host_timestamp_ns = delivered ? delivered : complete + 300'000;
    f.buffer = pool.acquire();
    a.onFrame(std::move(f));
  };
  for (size_t k = 1; k < kPulses; ++k)
    frame(0, k, 0);  // lost pulse 0; its first frame is the session's first
  const int64_t burst = t0 + 2 * kPeriod + kLatency + 1'000'000;
  frame(1, 1, burst);  // lost pulse 0, then pulses 1 and 2 together
  frame(1, 2, burst);
  for (size_t k = 3; k < kPulses; ++k)
    frame(1, k, 0);
  for (size_t k = 0; k < kPulses; ++k)
    frame(2, k, 0);
  a.poll();
  ASSERT_EQ(sets.size(), kPulses);
  for (size_t k = 0; k < kPulses; ++k) {
    EXPECT_EQ(sets[k].missing[0], k == 0) << k;
    EXPECT_EQ(sets[k].missing[1], k == 0) << k;
    EXPECT_FALSE(sets[k].missing[2]) << k;
    for (int c = 0; c < kCams; ++c)
      if (!sets[k].missing[c]) {
        EXPECT_EQ(sets[k].frames[c].frame_id, k) << "camera " << c;
      }
  }
  EXPECT_EQ(a.counters().frames_orphan.load(), 0u);
  EXPECT_EQ(a.counters().frames_matched.load(), 3 * kPulses - 2);
}

fs::path writeConfig(const std::string& text) {
  const fs::path p =
      fs::temp_directory_path() / ("handscan_cfg_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(p) << text;
  return p;
}

std::string configError(const std::string& text) {
  return testing::errorOf<ConfigError>(writeConfig(text),
                                       [](const fs::path& p) { loadDaemonConfig(p); });
}

// The one list of stages: every kind makes the stage of its name, and a stage that needs a
// calibration or a hand model says which is missing.
TEST(Stages, EveryKindIsMadeUnderItsNameAndSaysWhatItNeeds) {
  ASSERT_EQ(stageNameList(), "frame-stats, markers, oneshot");
  EXPECT_EQ(makeStage("frame-stats", "", "")->name(), "frame-stats");
  for (const StageKind& k : stageKinds()) {
    EXPECT_EQ(findStage(k.name), &k);
    if (!k.needs_calibration) continue;
    try {
      makeStage(k.name, "", "hand.yaml");
      ADD_FAILURE() << k.name << " made without a calibration";
    } catch (const std::runtime_error& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr("no calibration")) << k.name;
    }
  }
  EXPECT_TRUE(findStage("markers")->needs_hand_model);
  EXPECT_FALSE(findStage("oneshot")->needs_hand_model);
  EXPECT_EQ(findStage("Markers"), nullptr);
  EXPECT_THROW(makeStage("bogus", "", ""), std::invalid_argument);
  try {
    makeStage("markers", "/nonexistent/rig.yaml", "/nonexistent/hand.yaml");
    ADD_FAILURE() << "markers made from files that do not exist";
  } catch (const std::exception& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("/nonexistent/rig.yaml"));
  }
}

TEST(DaemonConfig, ErrorsNameTheKeyAndTheValue) {
  const std::string cams = "cameras:\n  - {name: a, driver: sim}\n";
  EXPECT_THAT(configError("trigger: {driver: usb}\n" + cams),
              HasSubstr("trigger.driver: expected sim, wire, gpiod or software (got 'usb')"));
  EXPECT_THAT(configError("pipeline: {threds: 2}\n" + cams),
              HasSubstr("pipeline.threds: unknown key"));
  EXPECT_THAT(configError("cameras:\n  - {name: a}\n  - {name: b, pixel_format: YUV}\n"),
              HasSubstr("cameras[1].pixel_format: expected Mono8, BayerRG8 or RGB8 (got 'YUV')"));
  EXPECT_THAT(configError("cameras:\n  - {name: a}\n  - {name: a}\n"),
              HasSubstr("cameras[1].name: duplicate 'a'"));
  EXPECT_THAT(configError("cameras:\n  - {name: a, driver: aravis}\n"),
              HasSubstr("cameras[0].id: required"));
  EXPECT_THAT(configError("pipeline: {max_in_flight: lots}\n" + cams),
              HasSubstr("pipeline.max_in_flight: wrong type (got 'lots')"));
  EXPECT_THAT(
      configError("pipeline: {stages: [frame-stats, blobs]}\n" + cams),
      HasSubstr(
          "pipeline.stages[1]: unknown stage 'blobs' (known: frame-stats, markers, oneshot)"));
  EXPECT_THAT(configError("storage: {root: /x}\n"), HasSubstr("cameras: missing"));
  EXPECT_THAT(configError("[1, 2"), HasSubstr("not valid YAML"));
}

// Values that were accepted silently, or ended the daemon with an uncaught exception (issue 21).
TEST(DaemonConfig, RefusesOutOfRangeNonFiniteAndDuplicateValuesNamingTheKey) {
  const std::string cams = "cameras:\n  - {name: a, driver: sim}\n";
  auto cam = [](const std::string& field) {
    return "cameras:\n  - {name: a, driver: sim, " + field + "}\n";
  };
  EXPECT_THAT(configError(cam("exposure_us: 1e12")),
              HasSubstr("cameras[0].exposure_us: must be 1..1e+06 us (got 1e12)"));
  EXPECT_THAT(configError(cam("gain_db: .inf")),
              HasSubstr("cameras[0].gain_db: must be -20..60 dB (got .inf)"));
  EXPECT_THAT(configError(cam("gain_db: .nan")), HasSubstr("cameras[0].gain_db: must be"));
  EXPECT_THAT(configError(cam("faults: {corrupt: 5}")),
              HasSubstr("cameras[0].faults.corrupt: must be 0..1 (got 5)"));
  EXPECT_THAT(configError(cam("faults: {stall_ms: -4}")),
              HasSubstr("cameras[0].faults.stall_ms: must be 0..60000 ms (got -4)"));
  EXPECT_THAT(configError(cam("width: 64000")),
              HasSubstr("cameras[0].width: must be 1..16384 px (got 64000)"));
  EXPECT_THAT(configError(cam("buffers: 2.5")),
              HasSubstr("cameras[0].buffers: must be a whole number"));
  EXPECT_THAT(configError("sim: {readout_us: -1e9}\n" + cams),
              HasSubstr("sim.readout_us: must be 0..1e+06 us (got -1e9)"));
  EXPECT_THAT(configError("pipeline: {ring: 4000000000}\n" + cams),
              HasSubstr("pipeline.ring: must be 2..65536 (got 4000000000)"));
  EXPECT_THAT(configError("pipeline: {stages: [{a: 1}]}\n" + cams),
              HasSubstr("pipeline.stages[0]: expected a stage name (got a map or list)"));
  EXPECT_THAT(configError("? [1, 2]\n: 3\n" + cams),
              HasSubstr("(top level): a key must be a name (got a map or list at line 1)"));
  EXPECT_THAT(configError("pipeline: {threads: 2, threads: 3}\n" + cams),
              HasSubstr("pipeline.threads: duplicate key (lines 1 and 1)"));
  EXPECT_THAT(configError("storage: {root: /a}\nstorage: {root: /b}\n" + cams),
              HasSubstr("storage: duplicate key (lines 1 and 2)"));
  EXPECT_THAT(configError("sim: {poses: 0}\n" + cams), HasSubstr("sim.poses: must be 1..100000"));
  EXPECT_THAT(configError("calibration: /nonexistent/rig.yaml\n" + cams),
              HasSubstr("calibration: no such file '/nonexistent/rig.yaml'"));
  EXPECT_THAT(configError("hand_model: /nonexistent/hand.yaml\n" + cams),
              HasSubstr("hand_model: no such file '/nonexistent/hand.yaml'"));
  // An exposure its set's deadline cannot wait for would leave every set without the camera.
  EXPECT_THAT(configError("pipeline: {set_timeout_ms: 50}\n" + cam("exposure_us: 60000")),
              HasSubstr("cameras[0].exposure_us: 60000 us plus sim.readout_us 1000 us is longer "
                        "than pipeline.set_timeout_ms 50 ms"));
  EXPECT_EQ(configError("pipeline: {set_timeout_ms: 50}\n" + cam("exposure_us: 40000")), "");
}

// A frame whose buffer is not width × height × pixel format is refused by the assembler and
// counted, its set left partial: recorded at the wrong size it would be unreadable.
TEST(FrameSetAssembler, RefusesAFrameOfTheWrongSizeAndCountsIt) {
  constexpr int kCams = 2;
  std::vector<CameraCounters> counters(kCams);
  std::vector<CameraCounters*> ptrs = {&counters[0], &counters[1]};
  AssemblerOptions o;
  o.cameras = kCams;
  o.expected_latency_ns = {5'000'000, 5'000'000};
  BufferPool pool(8, 3 * 8 * 4);
  std::vector<FrameSet> sets;
  FrameSetAssembler a(
      o, [&](FrameSet&& s) { sets.push_back(std::move(s)); }, ptrs.data());
  const int64_t t0 = monotonicNowNs() - 10'000'000'000;  // deadlines long gone
  for (uint64_t k = 0; k < 3; ++k)
    a.onTrigger({k, t0 + static_cast<int64_t>(k) * 100'000'000,
                 t0 + static_cast<int64_t>(k) * 100'000'000, false});
  for (int k = 0; k < 3; ++k)
    for (int cam = 0; cam < kCams; ++cam) {
      FrameRef f;
      f.camera = cam;
      f.frame_id = static_cast<uint64_t>(k);
      f.camera_timestamp_ns = t0 + k * 100'000'000 + 1000;
      f.host_timestamp_ns = t0 + k * 100'000'000 + 5'200'000;
      f.buffer = pool.acquire();
      PooledBuffer* b = f.buffer.get();
      b->width = 8;
      b->height = 4;
      b->format = PixelFormat::kBayerRG8;
      b->size = cam == 1 ? 3 * 8 * 4 : 8 * 4;  // camera 1 sends RGB bytes for a Bayer frame
      a.onFrame(std::move(f));
    }
  a.poll();
  EXPECT_EQ(counters[1].malformed.load(), 3u);
  EXPECT_EQ(counters[0].malformed.load(), 0u);
  ASSERT_GE(sets.size(), 2u);
  for (const auto& set : sets) {
    EXPECT_FALSE(set.missing[0]) << set.seq;
    EXPECT_TRUE(set.missing[1]) << set.seq;
    EXPECT_FALSE(set.frames[1].buffer) << set.seq;
  }
}

}  // namespace
}  // namespace handscan
