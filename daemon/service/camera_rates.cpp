#include "daemon/service/camera_rates.h"

#include <fmt/format.h>

namespace handscan::service {

std::vector<double> camerasFps(const std::deque<CounterSample>& samples, size_t cameras) {
  std::vector<double> fps(cameras, 0);
  if (samples.size() < 2) return fps;
  const CounterSample& b = samples.back();
  const CounterSample* a = &samples.front();
  for (const auto& x : samples)
    if (b.at - x.at >= std::chrono::seconds(1)) a = &x;
  const double dt = std::chrono::duration<double>(b.at - a->at).count();
  for (size_t i = 0; i < fps.size() && dt > 0; ++i)
    if (i < a->cameras.size() && i < b.cameras.size())
      fps[i] = static_cast<double>(b.cameras[i].completed - a->cameras[i].completed) / dt;
  return fps;
}

void keepLastSeconds(std::deque<CounterSample>& samples, CounterSample s) {
  samples.push_back(std::move(s));
  while (samples.size() > 2 &&
         samples.back().at - samples.front().at > std::chrono::milliseconds(2100))
    samples.pop_front();
}

namespace {
constexpr uint64_t kPulsesToJudge = 3;

std::string lostCauses(const CameraCounts& d) {
  std::string out;
  for (const auto& [n, v] : {std::pair{"incomplete", d.incomplete},
                             {"timeouts", d.timeouts},
                             {"underruns", d.underruns},
                             {"dropped", d.dropped},
                             {"malformed", d.malformed}})
    if (v > 0) out += fmt::format("{}{} {}", out.empty() ? "" : ", ", v, n);
  return out;
}
}  // namespace

Health rigHealth(const std::deque<CounterSample>& samples, size_t cameras) {
  Health h;
  h.cameras.assign(cameras, "");
  if (samples.empty()) return h;
  const CounterSample &a = samples.front(), &b = samples.back();
  const double dt = std::chrono::duration<double>(b.at - a.at).count();
  for (size_t i = 0; i < cameras && i < b.states.size(); ++i)
    if (b.states[i] == CameraState::kLost)
      h.cameras[i] = "lost: not answering on the network; reconnecting";
  // A session that started within the window: its pulses are all new.
  const uint64_t pulses = b.pulses >= a.pulses ? b.pulses - a.pulses : b.pulses;
  if (pulses < kPulsesToJudge || a.cameras.size() < cameras || b.cameras.size() < cameras) return h;
  size_t streaming = 0, stalled = 0;
  for (size_t i = 0; i < cameras; ++i) {
    if (b.states[i] != CameraState::kStreaming) continue;
    ++streaming;
    const CameraCounts d = since(b.cameras[i], a.cameras[i]);
    if (d.completed == 0 && d.framesLost() == 0) {
      ++stalled;
      h.cameras[i] = fmt::format(
          "stalled: no frame and no error for the last {} pulses ({:.1f} s); it streams and "
          "answers control",
          pulses, dt);
    } else if (d.framesLost() > 0) {
      h.cameras[i] = fmt::format("losing frames: {} of the last {} pulses' ({})", d.framesLost(),
                                 pulses, lostCauses(d));
    } else if (d.late > 0) {
      h.cameras[i] = fmt::format(
          "frames late: {} of the last {} pulses' came after their set had left", d.late, pulses);
    }
  }
  if (streaming >= 2 && stalled == streaming)
    h.trigger = fmt::format(
        "no camera answered the last {} pulses ({:.1f} s): the pulses do not reach the cameras "
        "(trigger line, cable)",
        pulses, dt);
  return h;
}

}  // namespace handscan::service
