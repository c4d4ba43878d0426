#pragma once

#include <string>

namespace handscan {

// GPIO lines of the real rig: one camera trigger line (all cameras), one projector strobe.
struct GpiodOptions {
  std::string chip = "gpiochip0";  // name or path
  int camera_line = -1;            // line offset on the chip
  int projector_line = -1;         // -1: no projector line
  int pulse_us = 100;              // high time of the camera pulse
  int projector_us = 5000;         // projector strobe: the exposure window
  bool active_low = false;
};

}  // namespace handscan
