// Pose parameters (the paper's eqs. 1–3): for each joint, how its child segment sits relative to
// its parent, as 7 numbers per pose, from the markers alone.
//
//   1. M_j: the rigid transform that best aligns (least squares, Kabsch) the parent segment's
//      markers in pose k to their positions in the reference pose (pose 0).
//   2. y_m = M_j · x_m for each marker m of the child segment in pose k: the child seen from a
//      parent held where it was in the reference pose.
//   3. (q_j, t_j): the least-squares rigid transform aligning y_m to the child's reference
//      markers; q_j a unit quaternion with w ≥ 0, t_j in mm.
//
// A joint is named by its child segment. Markers are matched by index; a marker missing in
// either pose (NaN) is left out of both fits. Fewer than 3 markers on the parent or on the child
// (or a collinear set): no value for that joint in that pose — never a zero, which would read as
// "the reference pose".
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "core/hand_model.h"

namespace handscan {

// One pose's markers: [segment][marker] in world mm, NaN where a marker was not seen.
using SegmentMarkers = std::vector<std::vector<Eigen::Vector3d>>;

struct JointPose {
  int child = -1;  // segment index: the joint's name
  int parent = -1;
  bool valid = false;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // w >= 0
  Eigen::Vector3d t = Eigen::Vector3d::Zero();            // mm
  int parent_markers = 0, child_markers = 0;              // markers used by each fit
};

// One entry per non-root segment of `model`, in segment order. \context Pure.
std::vector<JointPose> poseParameters(const HandModel& model, const SegmentMarkers& reference,
                                      const SegmentMarkers& pose);

}  // namespace handscan
