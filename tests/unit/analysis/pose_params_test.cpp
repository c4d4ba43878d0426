// Pose parameters (eqs. 1–3) on hand-made segments, against the closed form and against an
// independent least-squares fit (Eigen's umeyama).
#include "processing/analysis/pose_params.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <random>

namespace handscan {
namespace {

Eigen::Isometry3d motion(double angle_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(angle_deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  m.translation() = t;
  return m;
}

// A parent (4 markers) and a child (3 markers) in their reference pose.
HandModel twoSegments() {
  SegmentSpec palm{"palm", -1, {}, false, {}}, finger{"finger", 0, {}, false, {}};
  for (const auto& p : {Eigen::Vector3d(0, 0, 10), Eigen::Vector3d(40, 0, 12),
                        Eigen::Vector3d(0, 50, 9), Eigen::Vector3d(40, 50, 11)})
    palm.markers.push_back({"p", p});
  for (const auto& p :
       {Eigen::Vector3d(50, 10, 8), Eigen::Vector3d(70, 12, 9), Eigen::Vector3d(60, 20, 11)})
    finger.markers.push_back({"f", p});
  return HandModel({palm, finger});
}

SegmentMarkers referenceMarkers(const HandModel& h) {
  SegmentMarkers r;
  for (const auto& s : h.segments()) {
    r.emplace_back();
    for (const auto& m : s.markers)
      r.back().push_back(m.position);
  }
  return r;
}

SegmentMarkers moved(const SegmentMarkers& ref, const std::vector<Eigen::Isometry3d>& by) {
  SegmentMarkers out = ref;
  for (size_t s = 0; s < out.size(); ++s)
    for (auto& p : out[s])
      p = by[s] * p;
  return out;
}

TEST(PoseParams, EqualTheClosedFormOfTwoRigidMotions) {
  const HandModel h = twoSegments();
  const SegmentMarkers ref = referenceMarkers(h);
  // Parent moved by A, child by B: M = A⁻¹, y = A⁻¹·B·x0, and the fit of y to x0 is B⁻¹·A.
  const Eigen::Isometry3d A = motion(25, {0.2, 1, 0.3}, {10, -5, 30});
  const Eigen::Isometry3d B = motion(70, {1, -0.4, 0.2}, {-20, 15, 5});
  const auto joints = poseParameters(h, ref, moved(ref, {A, B}));
  ASSERT_EQ(joints.size(), 1u);
  const JointPose& j = joints[0];
  ASSERT_TRUE(j.valid);
  EXPECT_EQ(j.child, 1);
  EXPECT_EQ(j.parent, 0);
  const Eigen::Isometry3d want = B.inverse() * A;
  Eigen::Quaterniond q(want.linear());
  if (q.w() < 0) q.coeffs() *= -1;
  EXPECT_GE(j.q.w(), 0);
  EXPECT_NEAR((j.q.coeffs() - q.coeffs()).norm(), 0, 1e-9);
  EXPECT_NEAR((j.t - want.translation()).norm(), 0, 1e-9);
  // The reference pose is the identity.
  const auto zero = poseParameters(h, ref, ref);
  ASSERT_TRUE(zero[0].valid);
  EXPECT_NEAR(std::abs(zero[0].q.w()), 1, 1e-12);
  EXPECT_NEAR(zero[0].t.norm(), 0, 1e-9);
}

TEST(PoseParams, MatchAnIndependentLeastSquaresFitOnNoisyMarkers) {
  const HandModel h = twoSegments();
  const SegmentMarkers ref = referenceMarkers(h);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.2);
  SegmentMarkers pose =
      moved(ref, {motion(12, {0, 0, 1}, {3, 4, 5}), motion(40, {0, 1, 0}, {1, 2, 3})});
  for (auto& seg : pose)
    for (auto& p : seg)
      p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  const auto joints = poseParameters(h, ref, pose);
  ASSERT_TRUE(joints[0].valid);
  // Eigen's umeyama (no scaling) for both fits.
  auto matrix = [](const std::vector<Eigen::Vector3d>& v) {
    Eigen::Matrix3Xd m(3, v.size());
    for (size_t i = 0; i < v.size(); ++i)
      m.col(static_cast<Eigen::Index>(i)) = v[i];
    return m;
  };
  const Eigen::Matrix4d M = Eigen::umeyama(matrix(pose[0]), matrix(ref[0]), false);
  std::vector<Eigen::Vector3d> y;
  for (const auto& x : pose[1])
    y.push_back((M * x.homogeneous()).head<3>());
  const Eigen::Matrix4d T = Eigen::umeyama(matrix(y), matrix(ref[1]), false);
  Eigen::Quaterniond q(Eigen::Matrix3d(T.topLeftCorner<3, 3>()));
  if (q.w() < 0) q.coeffs() *= -1;
  EXPECT_NEAR((joints[0].q.coeffs() - q.coeffs()).norm(), 0, 1e-9);
  EXPECT_NEAR((joints[0].t - T.topRightCorner<3, 1>()).norm(), 0, 1e-9);
}

TEST(PoseParams, TooFewMarkersGiveNoValueNotZero) {
  const HandModel h = twoSegments();
  const SegmentMarkers ref = referenceMarkers(h);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  SegmentMarkers pose =
      moved(ref, {motion(10, {0, 0, 1}, {1, 0, 0}), motion(30, {1, 0, 0}, {0, 1, 0})});
  // One child marker missing: 2 left, no value.
  pose[1][2] = Eigen::Vector3d(nan, nan, nan);
  auto j = poseParameters(h, ref, pose);
  EXPECT_FALSE(j[0].valid);
  EXPECT_EQ(j[0].child_markers, 2);
  // Child whole again, two of the parent's four missing: 2 left, no value.
  pose = moved(ref, {motion(10, {0, 0, 1}, {1, 0, 0}), motion(30, {1, 0, 0}, {0, 1, 0})});
  pose[0][0] = pose[0][3] = Eigen::Vector3d(nan, nan, nan);
  j = poseParameters(h, ref, pose);
  EXPECT_FALSE(j[0].valid);
  EXPECT_EQ(j[0].parent_markers, 2);
  // One parent marker missing: 3 left, still exact.
  pose[0][3] = motion(10, {0, 0, 1}, {1, 0, 0}) * ref[0][3];
  j = poseParameters(h, ref, pose);
  EXPECT_TRUE(j[0].valid);
  EXPECT_EQ(j[0].parent_markers, 3);
}

}  // namespace
}  // namespace handscan
