#include "daemon/service/camera_rates.h"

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
    fps[i] = (b.completed[i] - a->completed[i]) / dt;
  return fps;
}

void keepLastSeconds(std::deque<CounterSample>& samples, CounterSample s) {
  samples.push_back(std::move(s));
  while (samples.size() > 2 &&
         samples.back().at - samples.front().at > std::chrono::milliseconds(2100))
    samples.pop_front();
}

}  // namespace handscan::service
