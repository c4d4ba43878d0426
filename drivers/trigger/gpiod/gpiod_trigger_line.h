// Trigger pulses on real GPIO lines through libgpiod 1.6 (the v1 API).
#pragma once

#include <string>

#include "drivers/trigger/gpiod/gpiod_options.h"
#include "drivers/trigger/trigger_line.h"

struct gpiod_chip;
struct gpiod_line;

namespace handscan {

class GpiodTriggerLine : public TriggerLine {
 public:
  // Throws std::runtime_error naming the chip or line that cannot be opened or requested.
  explicit GpiodTriggerLine(const GpiodOptions& options);
  ~GpiodTriggerLine() override;
  void pulse(const TriggerPulse& p) override;
  std::string describe() const override;

 private:
  GpiodOptions options_;
  gpiod_chip* chip_ = nullptr;
  gpiod_line* camera_ = nullptr;
  gpiod_line* projector_ = nullptr;
};

}  // namespace handscan
