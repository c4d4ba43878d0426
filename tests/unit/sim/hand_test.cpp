#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/hand_model.h"
#include "sim_fixture.h"
#include "simulator/effects.h"
#include "simulator/motion.h"

namespace handscan::sim {
namespace {

using testing::defaultSkin;

TEST(SimHand, HasTheEighteenSegmentsWithFourMarkersEach) {
  const HandModel model = defaultSkin().handModel();
  ASSERT_EQ(model.segments().size(), 18u);
  std::vector<std::string> names;
  for (const auto& s : model.segments()) {
    names.push_back(s.name);
    EXPECT_EQ(s.markers.size(), 4u) << s.name;
  }
  std::vector<std::string> standard = standardSegmentNames();
  std::sort(names.begin(), names.end());
  std::sort(standard.begin(), standard.end());
  EXPECT_EQ(names, standard);
  EXPECT_EQ(model.segments()[model.segmentIndex("M1")].parent, model.segmentIndex("M2"));
  EXPECT_EQ(model.segments()[model.segmentIndex("T3")].parent, model.segmentIndex("P1"));
  EXPECT_EQ(model.segments()[model.segmentIndex("W")].parent, -1);
}

TEST(SimHand, SkinIsAClosedMeshOfOverAHundredThousandTriangles) {
  const auto& mesh = defaultSkin().reference();
  EXPECT_GE(mesh.triangles.size(), 100000u);
  EXPECT_EQ(countBoundaryOrNonManifoldEdges(mesh), 0u);
}

TEST(SimHand, HasAdultHandSize) {
  const SkinModel& skin = defaultSkin();
  const auto& hand = skin.hand();
  const auto& v = skin.reference().vertices;
  const int p1 = hand.segmentIndex("P1"), p2 = hand.segmentIndex("P2");
  float ymin = 1e9f, ymax = -1e9f;
  for (size_t i = 0; i < v.size(); ++i)
    if (skin.vertexSegment()[i] == p1 || skin.vertexSegment()[i] == p2) {
      ymin = std::min(ymin, v[i].y());
      ymax = std::max(ymax, v[i].y());
    }
  EXPECT_NEAR(ymax - ymin, 85.0, 5.0) << "palm width (mm)";
  // Middle finger: from the MCP joint centre to the fingertip, along the finger.
  const auto& m3 = hand.segments()[hand.segmentIndex("M3")];
  const Eigen::Vector3d axis = m3.reference.linear().col(0);
  double reach = 0;
  for (size_t i = 0; i < v.size(); ++i)
    reach = std::max(reach, (v[i].cast<double>() - m3.reference.translation()).dot(axis));
  EXPECT_NEAR(reach, 82.0, 4.0) << "middle finger length (mm)";
}

TEST(SimHand, ReferencePoseHasNoDeformation) {
  const SkinModel& skin = defaultSkin();
  const PosedSkin p = skin.pose(referencePose(skin.hand()));
  float worst = 0;
  for (size_t i = 0; i < p.mesh.vertices.size(); ++i) {
    worst = std::max(worst, std::abs(p.deform_mm[i]));
    worst = std::max(worst, p.nonrigid_mm[i]);
    worst = std::max(worst, (p.mesh.vertices[i] - skin.reference().vertices[i]).norm());
  }
  EXPECT_LT(worst, 1e-4f);
}

HandPose flexed(const SkinModel& skin, const char* segment, double fraction) {
  HandPose pose = referencePose(skin.hand());
  const int s = skin.hand().segmentIndex(segment);
  pose.angles[s][0] = fraction * skin.hand().segments()[s].flex_max;
  solvePose(skin.hand(), pose);
  return pose;
}

TEST(SimHand, DeformationGrowsWithJointAngleAndStaysWithinFiveMillimetres) {
  const SkinModel& skin = defaultSkin();
  const int m2 = skin.hand().segmentIndex("M2");
  const auto& frame = skin.hand().segments()[m2].reference;
  double previous = 0;
  for (double f : {0.25, 0.5, 1.0}) {
    const PosedSkin p = skin.pose(flexed(skin, "M2", f));
    size_t argmax = 0, argmin = 0;
    for (size_t i = 0; i < p.deform_mm.size(); ++i) {
      if (p.deform_mm[i] > p.deform_mm[argmax]) argmax = i;
      if (p.deform_mm[i] < p.deform_mm[argmin]) argmin = i;
      ASSERT_LE(std::abs(p.deform_mm[i]), 5.0f);
    }
    EXPECT_GT(p.deform_mm[argmax], previous + 0.1) << "bulge must grow with flexion " << f;
    previous = p.deform_mm[argmax];
    // Bulge on the flexor (palmar, -z) side, folds on the extensor (dorsal, +z) side of the PIP.
    const Eigen::Vector3d bulge =
        frame.inverse() * skin.reference().vertices[argmax].cast<double>();
    const Eigen::Vector3d fold = frame.inverse() * skin.reference().vertices[argmin].cast<double>();
    EXPECT_LT(bulge.z(), 0);
    EXPECT_GT(fold.z(), 0);
    EXPECT_LT(std::abs(bulge.x()), skin.hand().segments()[m2].joint_support);
  }
}

// The `deformation` model (SkinDeformation): every joint's displacement times its scale, clamped
// at its limit. At the wrist (P1, bulge 3.5 mm) fully flexed, the ideal skin's largest bulge
// grows by 1.6 to about 5.6 mm; the markers' rigid skin stays rigid.
TEST(SimHand, TheDeformationModelScalesEveryJointsDisplacementAndClampsAtItsLimit) {
  const SkinModel& ideal = defaultSkin();
  const SkinDeformation model;
  SkinOptions o = ideal.options();
  o.deformation_scale = model.scale;
  o.deformation_limit_mm = model.limit_mm;
  const SkinModel real(ideal.hand(), o);
  ASSERT_EQ(real.reference().vertices.size(), ideal.reference().vertices.size());
  for (const char* joint : {"P1", "M3", "I2"}) {
    const HandPose pose = flexed(ideal, joint, 1.0);
    const PosedSkin a = ideal.pose(pose), b = real.pose(pose);
    float most_a = 0, most_b = 0;
    for (size_t i = 0; i < a.deform_mm.size(); ++i) {
      const float want =
          std::clamp(a.deform_mm[i] * static_cast<float>(model.scale),
                     -static_cast<float>(model.limit_mm), static_cast<float>(model.limit_mm));
      ASSERT_NEAR(b.deform_mm[i], want, 1e-4f) << joint << " vertex " << i;
      most_a = std::max(most_a, a.deform_mm[i]);
      most_b = std::max(most_b, b.deform_mm[i]);
    }
    std::printf("%s fully flexed: largest bulge %.2f mm, %.2f mm with the model\n", joint, most_a,
                most_b);
    EXPECT_NEAR(most_b, most_a * model.scale, 1e-3) << joint;
  }
  const PosedSkin wrist = real.pose(flexed(ideal, "P1", 1.0));
  EXPECT_GT(*std::max_element(wrist.deform_mm.begin(), wrist.deform_mm.end()), 4.3f)
      << "the seed's Fig. 10 scale at the wrist";
}

TEST(SimHand, MarkersSitOnRigidSkinInEveryPose) {
  const SkinModel& skin = defaultSkin();
  const auto& ref = skin.reference().vertices;
  const double r = skin.options().marker_radius + 0.5;
  for (int k : {0, 3, 7, 11, 19}) {
    const HandPose pose = scriptedPose(skin.hand(), "mixed", k, 20, 1);
    const PosedSkin p = skin.pose(pose);
    for (const auto& m : skin.markers()) {
      int under = 0;
      double nearest = 1e9;
      const Eigen::Vector3d truth = pose.world_from_segment[m.segment] * m.local_position;
      for (size_t i = 0; i < ref.size(); ++i) {
        if ((ref[i].cast<double>() - m.reference_position).norm() > r) continue;
        ++under;
        EXPECT_LT(p.nonrigid_mm[i], 1e-3f) << m.name << " pose " << k;
        EXPECT_LT(std::abs(p.deform_mm[i]), 1e-3f) << m.name << " pose " << k;
        nearest = std::min(nearest, (p.mesh.vertices[i].cast<double>() - truth).norm());
      }
      EXPECT_GT(under, 3) << m.name;
      EXPECT_LT(nearest, 1.0) << m.name << ": the truth marker must lie on the posed skin";
    }
  }
}

TEST(SimMotion, PoseZeroIsReferenceAndScriptsAreDeterministic) {
  const auto& hand = defaultSkin().hand();
  for (const auto& motion : motionNames()) {
    const HandPose p0 = scriptedPose(hand, motion, 0, 10, 5);
    for (size_t s = 0; s < hand.segments().size(); ++s)
      EXPECT_TRUE(p0.world_from_segment[s].isApprox(hand.segments()[s].reference, 1e-12));
    const HandPose a = scriptedPose(hand, motion, 4, 10, 5);
    const HandPose b = scriptedPose(hand, motion, 4, 10, 5);
    double moved = 0;
    for (size_t s = 0; s < hand.segments().size(); ++s) {
      EXPECT_TRUE(a.world_from_segment[s].isApprox(b.world_from_segment[s], 0));
      moved = std::max(moved, (a.world_from_segment[s].translation() -
                               hand.segments()[s].reference.translation())
                                  .norm());
    }
    EXPECT_GT(moved, 5.0) << motion << " must move the hand";
  }
  const HandPose s1 = scriptedPose(hand, "mixed", 4, 10, 1);
  const HandPose s2 = scriptedPose(hand, "mixed", 4, 10, 2);
  EXPECT_FALSE(s1.world_from_segment[5].isApprox(s2.world_from_segment[5], 1e-6));
  EXPECT_THROW(scriptedPose(hand, "juggle", 1, 10, 1), std::invalid_argument);
}

}  // namespace
}  // namespace handscan::sim
