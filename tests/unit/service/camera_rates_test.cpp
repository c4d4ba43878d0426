// The cameras' frame rates and health from the housekeeping thread's counter samples.
#include "daemon/service/camera_rates.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace handscan::service {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using ::testing::HasSubstr;

// A sample at `ms` of streaming cameras that completed `completed` frames each.
CounterSample sample(int ms, std::vector<uint64_t> completed, uint64_t pulses = 0) {
  CounterSample s;
  s.at = Clock::time_point{} + milliseconds(ms);
  s.pulses = pulses;
  for (const uint64_t c : completed) {
    CameraCounts k;
    k.completed = c;
    s.cameras.push_back(k);
    s.states.push_back(CameraState::kStreaming);
  }
  return s;
}

TEST(CameraRates, OverTheLastSecondFromTheNewestSample) {
  std::deque<CounterSample> samples;
  EXPECT_EQ(camerasFps(samples, 2), (std::vector<double>{0, 0}));
  // Camera 0 at 30 fps for the first second, then 60; camera 1 stalls after 1 s.
  uint64_t a = 0, b = 0;
  for (int k = 0; k <= 20; ++k) {
    keepLastSeconds(samples, sample(100 * k, {a, b}));
    a += k < 10 ? 3 : 6;
    b += k < 10 ? 3 : 0;
  }
  // 21 samples over 2 s: those more than 2.1 s older than the newest are forgotten (none yet).
  EXPECT_EQ(samples.size(), 21u);
  const auto fps = camerasFps(samples, 2);
  EXPECT_DOUBLE_EQ(fps[0], 60);  // from 1.0 s to 2.0 s
  EXPECT_DOUBLE_EQ(fps[1], 0);
  for (int k = 21; k <= 40; ++k)
    keepLastSeconds(samples, sample(100 * k, {a, b}));
  EXPECT_EQ(samples.size(), 22u) << "2.1 s of 100 ms samples";
  EXPECT_EQ(samples.front().at, Clock::time_point{} + milliseconds(1900));
}

TEST(CameraRates, UnderASecondOfSamplesUsesTheOldest) {
  std::deque<CounterSample> samples;
  keepLastSeconds(samples, sample(0, {10}));
  EXPECT_EQ(camerasFps(samples, 1), (std::vector<double>{0}));
  keepLastSeconds(samples, sample(500, {25}));
  EXPECT_DOUBLE_EQ(camerasFps(samples, 1)[0], 30);
  // Two samples at the same instant: no rate rather than a division by zero.
  std::deque<CounterSample> same = {sample(0, {1}), sample(0, {9})};
  EXPECT_EQ(camerasFps(same, 1)[0], 0);
}

// Two seconds at 30 Hz: 60 pulses, and what each of four cameras did meanwhile.
TEST(CameraHealth, NamesTheStalledTheLostTheLosingAndTheLateAndNothingForTheHealthy) {
  std::deque<CounterSample> samples = {sample(0, {100, 100, 100, 100, 100}, 100),
                                       sample(2000, {160, 100, 100, 150, 160}, 160)};
  CounterSample& now = samples.back();
  now.states[2] = CameraState::kLost;
  now.cameras[3].timeouts = 7;  // 10 frames short: 7 timed out, 3 incomplete
  now.cameras[3].incomplete = 3;
  now.cameras[4].late = 4;
  const Health h = rigHealth(samples, 5);
  EXPECT_EQ(h.cameras[0], "");
  EXPECT_THAT(h.cameras[1], HasSubstr("stalled: no frame and no error for the last 60 pulses"));
  EXPECT_THAT(h.cameras[2], HasSubstr("lost"));
  EXPECT_EQ(h.cameras[3], "losing frames: 10 of the last 60 pulses' (3 incomplete, 7 timeouts)");
  EXPECT_THAT(h.cameras[4], HasSubstr("frames late: 4 of the last 60"));
  EXPECT_EQ(h.trigger, "") << "one camera stalled is the camera, not the trigger";
}

TEST(CameraHealth, EveryCameraSilentWhileThePulsesWentOutIsTheTrigger) {
  const std::deque<CounterSample> samples = {sample(0, {50, 50, 50}, 50),
                                             sample(2000, {50, 50, 50}, 110)};
  const Health h = rigHealth(samples, 3);
  EXPECT_THAT(h.trigger, HasSubstr("no camera answered the last 60 pulses"));
  for (const auto& c : h.cameras)
    EXPECT_THAT(c, HasSubstr("stalled"));
}

TEST(CameraHealth, SaysNothingWithoutPulsesToJudgeBy) {
  // No session (pulses 0), or one at a low rate: 2 pulses are too few to call a camera stalled.
  for (const uint64_t pulses : {0u, 2u}) {
    const std::deque<CounterSample> samples = {sample(0, {5, 5}, 10),
                                               sample(2000, {5, 5}, 10 + pulses)};
    const Health h = rigHealth(samples, 2);
    EXPECT_EQ(h.cameras, (std::vector<std::string>{"", ""})) << pulses << " pulses";
    EXPECT_EQ(h.trigger, "");
  }
  // A lost camera is said at once.
  std::deque<CounterSample> samples = {sample(0, {5}), sample(100, {5})};
  samples.back().states[0] = CameraState::kLost;
  EXPECT_THAT(rigHealth(samples, 1).cameras[0], HasSubstr("lost"));
  // A new session: its pulse count restarted below the window's first.
  samples = {sample(0, {5, 5}, 900), sample(2000, {5, 65}, 60)};
  EXPECT_THAT(rigHealth(samples, 2).cameras[0], HasSubstr("stalled"));
  EXPECT_EQ(rigHealth(samples, 2).cameras[1], "");
}

}  // namespace
}  // namespace handscan::service
