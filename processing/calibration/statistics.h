// Internal to processing/calibration: the median the figures and the robust steps use.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace handscan::calib::detail {

// The middle value (the upper of the two middle ones for an even count); 0 for none.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace handscan::calib::detail
