#include "core/hand_model.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/support/error_of.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path writeText(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
  return p;
}

std::string loadError(const std::string& text) {
  const testing::TempDir tmp("handscan_hm");
  return testing::errorOf<HandModelError>(writeText(tmp / "bad.yaml", text),
                                          [](const fs::path& p) { HandModel::load(p); });
}

TEST(HandModel, RoundTripKeepsTreeAndMarkers) {
  std::vector<SegmentSpec> segs = {{"W", -1, {{"W_1", {1, 2, 3}}}},
                                   {"P1", 0, {{"P1_1", {4, 5, 6}}, {"P1_2", {-1, 0.5, 2}}}},
                                   {"I3", 1, {}}};
  const HandModel hand(segs);
  const testing::TempDir tmp("handscan_hm");
  const fs::path p = writeText(tmp / "hand.yaml", "");
  hand.save(p);
  const HandModel back = HandModel::load(p);
  fs::remove(p);
  ASSERT_EQ(back.segments().size(), 3u);
  EXPECT_EQ(back.segments()[2].parent, 1);
  EXPECT_EQ(back.segments()[0].parent, -1);
  EXPECT_EQ(back.children(1), std::vector<int>{2});
  ASSERT_EQ(back.segments()[1].markers.size(), 2u);
  EXPECT_EQ(back.segments()[1].markers[1].name, "P1_2");
  EXPECT_DOUBLE_EQ(back.segments()[1].markers[1].position.y(), 0.5);
  EXPECT_EQ(back.markerCount(), 3u);
}

TEST(HandModel, RejectsUnknownParentNamingTheField) {
  EXPECT_THAT(loadError("segments:\n  - {name: W, parent: null}\n  - {name: P1, parent: X}\n"),
              HasSubstr("segments[1].parent: unknown or later segment 'X'"));
}

TEST(HandModel, RejectsBadMarkerPosition) {
  EXPECT_THAT(loadError("segments:\n  - {name: W, markers: [{name: a, position: [1, 2]}]}\n"),
              HasSubstr("segments[0].markers[0].position"));
}

TEST(HandModel, RejectsTwoRoots) {
  EXPECT_THAT(loadError("segments:\n  - {name: W}\n  - {name: X}\n"),
              HasSubstr("exactly one root"));
}

TEST(HandModel, StandardNamesAreTheEighteenSegments) {
  EXPECT_EQ(standardSegmentNames().size(), 18u);
}

}  // namespace
}  // namespace handscan
