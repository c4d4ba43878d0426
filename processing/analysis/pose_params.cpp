#include "processing/analysis/pose_params.h"

#include <cmath>

#include "processing/markers/rigid_fit.h"

namespace handscan {
namespace {

bool seen(const Eigen::Vector3d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

// The markers of segment `s` seen in both poses, as (pose, reference) pairs.
void pairs(const SegmentMarkers& reference, const SegmentMarkers& pose, int s,
           std::vector<Eigen::Vector3d>* in_pose, std::vector<Eigen::Vector3d>* in_reference) {
  in_pose->clear();
  in_reference->clear();
  if (s < 0 || static_cast<size_t>(s) >= pose.size() || static_cast<size_t>(s) >= reference.size())
    return;
  const size_t n = std::min(pose[s].size(), reference[s].size());
  for (size_t m = 0; m < n; ++m)
    if (seen(pose[s][m]) && seen(reference[s][m])) {
      in_pose->push_back(pose[s][m]);
      in_reference->push_back(reference[s][m]);
    }
}

}  // namespace

std::vector<JointPose> poseParameters(const HandModel& model, const SegmentMarkers& reference,
                                      const SegmentMarkers& pose) {
  std::vector<JointPose> out;
  std::vector<Eigen::Vector3d> parent_k, parent_0, child_k, child_0;
  for (size_t c = 0; c < model.segments().size(); ++c) {
    const int p = model.segments()[c].parent;
    if (p < 0) continue;
    JointPose j;
    j.child = static_cast<int>(c);
    j.parent = p;
    pairs(reference, pose, p, &parent_k, &parent_0);
    pairs(reference, pose, static_cast<int>(c), &child_k, &child_0);
    j.parent_markers = static_cast<int>(parent_k.size());
    j.child_markers = static_cast<int>(child_k.size());
    const RigidFit m = fitRigid(parent_k, parent_0);  // eq. 1: parent back to the reference
    if (m.valid && child_k.size() >= 3) {
      std::vector<Eigen::Vector3d> y(child_k.size());
      for (size_t i = 0; i < y.size(); ++i)
        y[i] = m.transform * child_k[i];        // eq. 2
      const RigidFit f = fitRigid(y, child_0);  // eq. 3
      if (f.valid) {
        j.valid = true;
        j.q = Eigen::Quaterniond(f.transform.linear()).normalized();
        if (j.q.w() < 0) j.q.coeffs() *= -1;
        j.t = f.transform.translation();
      }
    }
    out.push_back(j);
  }
  return out;
}

}  // namespace handscan
