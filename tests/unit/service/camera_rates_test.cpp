// The cameras' frame rates from the housekeeping thread's counter samples.
#include "daemon/service/camera_rates.h"

#include <gtest/gtest.h>

namespace handscan::service {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

TEST(CameraRates, OverTheLastSecondFromTheNewestSample) {
  std::deque<CounterSample> samples;
  const Clock::time_point t0{};
  EXPECT_EQ(camerasFps(samples, 2), (std::vector<double>{0, 0}));
  // Camera 0 at 30 fps for the first second, then 60; camera 1 stalls after 1 s.
  uint64_t a = 0, b = 0;
  for (int k = 0; k <= 20; ++k) {
    keepLastSeconds(samples, {t0 + milliseconds(100 * k), {a, b}});
    a += k < 10 ? 3 : 6;
    b += k < 10 ? 3 : 0;
  }
  // 21 samples over 2 s: those more than 2.1 s older than the newest are forgotten (none yet).
  EXPECT_EQ(samples.size(), 21u);
  const auto fps = camerasFps(samples, 2);
  EXPECT_DOUBLE_EQ(fps[0], 60);  // from 1.0 s to 2.0 s
  EXPECT_DOUBLE_EQ(fps[1], 0);
  for (int k = 21; k <= 40; ++k)
    keepLastSeconds(samples, {t0 + milliseconds(100 * k), {a, b}});
  EXPECT_EQ(samples.size(), 22u) << "2.1 s of 100 ms samples";
  EXPECT_EQ(samples.front().at, t0 + milliseconds(1900));
}

TEST(CameraRates, UnderASecondOfSamplesUsesTheOldest) {
  std::deque<CounterSample> samples;
  const Clock::time_point t0{};
  keepLastSeconds(samples, {t0, {10}});
  EXPECT_EQ(camerasFps(samples, 1), (std::vector<double>{0}));
  keepLastSeconds(samples, {t0 + milliseconds(500), {25}});
  EXPECT_DOUBLE_EQ(camerasFps(samples, 1)[0], 30);
  // Two samples at the same instant: no rate rather than a division by zero.
  std::deque<CounterSample> same = {{t0, {1}}, {t0, {9}}};
  EXPECT_EQ(camerasFps(same, 1)[0], 0);
}

}  // namespace
}  // namespace handscan::service
