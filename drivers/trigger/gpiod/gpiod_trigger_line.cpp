#include "drivers/trigger/gpiod/gpiod_trigger_line.h"

#include <gpiod.h>
#include <time.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace handscan {
namespace {
void sleepUs(int us) {
  timespec ts{0, static_cast<long>(us) * 1000};
  while (ts.tv_nsec >= 1000000000) {
    ts.tv_sec++;
    ts.tv_nsec -= 1000000000;
  }
  nanosleep(&ts, nullptr);
}
}  // namespace

GpiodTriggerLine::GpiodTriggerLine(const GpiodOptions& o) : options_(o) {
  chip_ = o.chip.find('/') != std::string::npos ? gpiod_chip_open(o.chip.c_str())
                                                : gpiod_chip_open_by_name(o.chip.c_str());
  if (!chip_)
    throw std::runtime_error("chip: cannot open '" + o.chip + "': " + std::strerror(errno));
  const int flags = o.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
  auto request = [&](int offset, const char* what) -> gpiod_line* {
    gpiod_line* l = gpiod_chip_get_line(chip_, static_cast<unsigned>(offset));
    if (!l)
      throw std::runtime_error(std::string(what) + ": no line " + std::to_string(offset) + " on " +
                               o.chip);
    if (gpiod_line_request_output_flags(l, "handscand", flags, 0) != 0)
      throw std::runtime_error(std::string(what) + ": cannot request line " +
                               std::to_string(offset) + " of " + o.chip + ": " +
                               std::strerror(errno));
    return l;
  };
  try {
    camera_ = request(o.camera_line, "camera_line");
    if (o.projector_line >= 0) projector_ = request(o.projector_line, "projector_line");
  } catch (...) {
    gpiod_chip_close(chip_);
    throw;
  }
}

GpiodTriggerLine::~GpiodTriggerLine() {
  if (camera_) gpiod_line_release(camera_);
  if (projector_) gpiod_line_release(projector_);
  if (chip_) gpiod_chip_close(chip_);
}

void GpiodTriggerLine::pulse(const TriggerPulse& p) {
  // The projector strobe opens with the exposure and outlasts the trigger pulse.
  if (projector_ && p.projector) gpiod_line_set_value(projector_, 1);
  gpiod_line_set_value(camera_, 1);
  sleepUs(options_.pulse_us);
  gpiod_line_set_value(camera_, 0);
  if (projector_ && p.projector) {
    if (options_.projector_us > options_.pulse_us)
      sleepUs(options_.projector_us - options_.pulse_us);
    gpiod_line_set_value(projector_, 0);
  }
}

std::string GpiodTriggerLine::describe() const {
  return "gpiod " + options_.chip + " line " + std::to_string(options_.camera_line) +
         (projector_ ? " projector line " + std::to_string(options_.projector_line) : "");
}

}  // namespace handscan
