#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "drivers/trigger/gpiod/gpiod_trigger_line.h"

namespace handscan {
namespace {

TEST(GpiodTriggerLine, NamesTheChipItCannotOpen) {
  GpiodOptions o;
  o.chip = "gpiochip-does-not-exist";
  o.camera_line = 3;
  try {
    GpiodTriggerLine line(o);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("gpiochip-does-not-exist"));
  }
}

}  // namespace
}  // namespace handscan
