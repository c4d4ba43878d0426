// The cameras' frame rates and health as the service shows them: from samples of their
// counters (the housekeeping thread's, every 100 ms), over the last seconds.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "drivers/camera/camera_device.h"

namespace handscan::service {

struct CounterSample {
  std::chrono::steady_clock::time_point at;
  uint64_t pulses = 0;  // the running session's trigger pulses; 0 with none running
  std::vector<CameraCounts> cameras;
  std::vector<CameraState> states;
};

// Each camera's frames per second between the newest sample and the newest one at least 1 s
// before it (the oldest when none is); 0 with fewer than two samples.
std::vector<double> camerasFps(const std::deque<CounterSample>& samples, size_t cameras);

// Appends `s` and forgets what is more than 2.1 s older than it (keeping two at least).
void keepLastSeconds(std::deque<CounterSample>& samples, CounterSample s);

// What is wrong now, in words ("" when nothing), over the samples kept (about 2 s): for each
// camera, lost (gone from the network, being reconnected); stalled (triggered, streaming, but
// no frame and no error for 3 pulses and more); losing frames (with the causes); or frames
// late (after their set had left). Nothing is said while fewer than 3 pulses went out.
struct Health {
  std::vector<std::string> cameras;
  // Every camera stalled at once, while the daemon pulsed: the pulses do not reach them.
  std::string trigger;
};
Health rigHealth(const std::deque<CounterSample>& samples, size_t cameras);

}  // namespace handscan::service
