// The cameras' frame rates as the service shows them: from samples of their completed-frame
// counters (the housekeeping thread's, every 100 ms), over the last second.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <vector>

namespace handscan::service {

struct CounterSample {
  std::chrono::steady_clock::time_point at;
  std::vector<uint64_t> completed;  // per camera
};

// Each camera's frames per second between the newest sample and the newest one at least 1 s
// before it (the oldest when none is); 0 with fewer than two samples.
std::vector<double> camerasFps(const std::deque<CounterSample>& samples, size_t cameras);

// Appends `s` and forgets what is more than 2.1 s older than it (keeping two at least).
void keepLastSeconds(std::deque<CounterSample>& samples, CounterSample s);

}  // namespace handscan::service
