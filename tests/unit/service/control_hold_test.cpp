// The control hold's rules (daemon/service/control_hold.h), without a rig or a clock.
#include "daemon/service/control_hold.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "daemon/service/requests.h"

namespace handscan::service {
namespace {

using ::testing::HasSubstr;

std::string refusal(const std::function<void()>& f) {
  try {
    f();
  } catch (const ServiceError& e) {
    EXPECT_EQ(e.code(), ErrorCode::kFailedPrecondition);
    return e.what();
  }
  return "";
}

TEST(ControlHold, TheFirstChangingCallTakesItAndAnotherIsRefusedNamingTheHolder) {
  ControlHold h;
  EXPECT_EQ(h.holder(), "");
  h.require("ana", 100);
  EXPECT_EQ(h.holder(), "ana");
  EXPECT_FALSE(h.explicitHold());
  EXPECT_EQ(h.sinceUnixNs(), 100);
  h.require("ana", 200);  // the holder may go on; the time is when it was taken
  EXPECT_EQ(h.sinceUnixNs(), 100);
  EXPECT_THAT(refusal([&] { h.require("ben", 300); }),
              HasSubstr("control is held by ana; they can release it"));
  EXPECT_EQ(h.holder(), "ana") << "a refused call changes nothing";
  h.endImplicit(400);
  EXPECT_EQ(h.holder(), "");
  EXPECT_EQ(h.sinceUnixNs(), 0);
  h.require("ben", 500);
  EXPECT_EQ(h.holder(), "ben");
}

TEST(ControlHold, AnExplicitHoldOutlastsCallsAndIsTakenOnlyByForce) {
  ControlHold h;
  EXPECT_EQ(h.take("ana", false, 10), "");
  EXPECT_TRUE(h.explicitHold());
  h.endImplicit(20);
  EXPECT_EQ(h.holder(), "ana") << "an explicit hold stays after a call";
  EXPECT_THAT(refusal([&] { h.take("ben", false, 30); }),
              HasSubstr("control is held by ana; take it with force"));
  EXPECT_THAT(refusal([&] { h.checkRelease("ben"); }), HasSubstr("held by ana, not by ben"));
  EXPECT_EQ(h.take("ben", true, 40), "ana");
  EXPECT_EQ(h.holder(), "ben");
  EXPECT_EQ(h.sinceUnixNs(), 40);
  EXPECT_EQ(refusal([&] { h.checkRelease("ben"); }), "");
  EXPECT_EQ(h.take("ben", false, 50), "") << "taking what one holds";
  EXPECT_EQ(h.sinceUnixNs(), 40);
}

}  // namespace
}  // namespace handscan::service
