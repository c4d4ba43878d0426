#include "simulator/motion.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "sim_fixture.h"

namespace handscan::sim {
namespace {

using testing::defaultSkin;

constexpr double kDeg = M_PI / 180.0;
// The dome and the projector aim here (simulator/rig_layout.cpp).
const Eigen::Vector3d kVolumeCentre(-15, 0, 0);

// Roll about world x of the root's world motion (yaw · pitch · roll order), degrees.
double rootRollDeg(const HandGeometry& hand, const HandPose& pose) {
  const int w = hand.segmentIndex("W");
  const Eigen::Matrix3d R =
      pose.world_from_segment[w].linear() * hand.segments()[w].reference.linear().transpose();
  return std::atan2(R(2, 1), R(2, 2)) / kDeg;
}

TEST(SimSurvey, PoseZeroIsTheReferencePose) {
  const auto& hand = defaultSkin().hand();
  for (int count : {2, 12, 40}) {
    const HandPose p0 = scriptedPose(hand, "survey", 0, count, 7);
    EXPECT_TRUE(p0.root_motion.isApprox(Eigen::Isometry3d::Identity(), 1e-12));
    for (size_t s = 0; s < hand.segments().size(); ++s)
      EXPECT_TRUE(p0.world_from_segment[s].isApprox(hand.segments()[s].reference, 1e-12));
  }
}

TEST(SimSurvey, RollsTheWholeHandPalmUpAndBackOverFortyPoses) {
  const auto& hand = defaultSkin().hand();
  double lo = 0, hi = 0;
  for (int k = 1; k < 40; ++k) {
    const double roll = rootRollDeg(hand, scriptedPose(hand, "survey", k, 40, 1));
    lo = std::min(lo, roll);
    hi = std::max(hi, roll);
  }
  EXPECT_GE(hi - lo, 300.0) << "roll span (deg): " << lo << " .. " << hi;
  EXPECT_GE(hi, 150.0);
  EXPECT_LE(lo, -150.0);
}

TEST(SimSurvey, SpreadsTheRollEvenlyForAnyPoseCount) {
  const auto& hand = defaultSkin().hand();
  for (int count : {3, 7, 12, 40}) {
    std::vector<double> rolls = {0};
    for (int k = 1; k < count; ++k)
      rolls.push_back(rootRollDeg(hand, scriptedPose(hand, "survey", k, count, 1)));
    std::sort(rolls.begin(), rolls.end());
    double widest = 0;
    for (size_t i = 1; i < rolls.size(); ++i)
      widest = std::max(widest, rolls[i] - rolls[i - 1]);
    // count − 1 moving poses evenly over 330° of roll, pose 0 at 0°.
    const double spacing = 330.0 / (count - 1);
    EXPECT_LT(widest, spacing + 0.5) << count << " poses";
    EXPECT_GT(rolls.back() - rolls.front(), 330.0 - spacing - 0.5) << count << " poses";
  }
}

TEST(SimSurvey, KeepsTheHandWithinOneHundredFiftyMillimetresOfTheVolumeCentre) {
  const auto& hand = defaultSkin().hand();
  for (uint64_t seed : {1, 2, 3}) {
    for (int k = 0; k < 40; ++k) {
      const HandPose pose = scriptedPose(hand, "survey", k, 40, seed);
      for (size_t s = 0; s < hand.segments().size(); ++s) {
        const auto& T = pose.world_from_segment[s];
        const double origin = (T.translation() - kVolumeCentre).norm();
        EXPECT_LT(origin, 150.0) << hand.segments()[s].name << " pose " << k << " seed " << seed;
        if (!hand.segments()[s].is_tip) continue;
        const Eigen::Vector3d tip = T * Eigen::Vector3d(hand.segments()[s].length, 0, 0);
        EXPECT_LT((tip - kVolumeCentre).norm(), 150.0)
            << hand.segments()[s].name << " tip, pose " << k << " seed " << seed;
      }
    }
  }
}

TEST(SimSurvey, TurnsThePalmTowardsTheProjectorInSomePoses) {
  const auto& hand = defaultSkin().hand();
  const int p1 = hand.segmentIndex("P1");
  int dorsal_up = 0, palm_up = 0;
  for (int k = 1; k < 40; ++k) {
    const HandPose pose = scriptedPose(hand, "survey", k, 40, 1);
    // The segment z axis is dorsal: the back of the hand faces +z in the reference pose.
    const double up = pose.world_from_segment[p1].linear().col(2).z();
    dorsal_up += up > 0.5;
    palm_up += up < -0.5;
  }
  EXPECT_GE(dorsal_up, 8);
  EXPECT_GE(palm_up, 8);
}

TEST(SimSurvey, FlexesTheFingersAndIsDeterministicForASeed) {
  const auto& hand = defaultSkin().hand();
  double flexed = 0;
  for (int k = 1; k < 40; ++k) {
    const HandPose a = scriptedPose(hand, "survey", k, 40, 4);
    const HandPose b = scriptedPose(hand, "survey", k, 40, 4);
    for (size_t s = 0; s < hand.segments().size(); ++s)
      EXPECT_TRUE(a.world_from_segment[s].isApprox(b.world_from_segment[s], 0));
    flexed = std::max(flexed, a.angles[hand.segmentIndex("M2")][0]);
  }
  EXPECT_GT(flexed, 30 * kDeg) << "the PIP joints must flex so the skin deforms";
  const HandPose s1 = scriptedPose(hand, "survey", 5, 40, 1);
  const HandPose s2 = scriptedPose(hand, "survey", 5, 40, 2);
  EXPECT_FALSE(s1.world_from_segment[5].isApprox(s2.world_from_segment[5], 1e-6));
}

TEST(SimMotionNames, AnUnknownMotionIsNamedWithTheKnownOnes) {
  const auto& hand = defaultSkin().hand();
  try {
    scriptedPose(hand, "juggle", 1, 10, 1);
    ADD_FAILURE() << "expected a refusal";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("'juggle'"));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("mixed, flex-wave"));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("survey"));
  }
}

}  // namespace
}  // namespace handscan::sim
