// The calibration suites' board clip: 8 cameras at 800×600 (all of them scanners) and 40 board
// poses, enough views for every camera; then the projector's poses (12 unless changed).
#pragma once

#include <filesystem>

#include "simulator/calibration_clip.h"

namespace handscan::testing {

inline sim::CalibrationClipOptions boardClipOptions(const std::filesystem::path& out) {
  sim::CalibrationClipOptions o;
  o.out = out;
  o.cameras = 8;
  o.width = 800;
  o.height = 600;
  o.poses = 40;
  return o;
}

}  // namespace handscan::testing
