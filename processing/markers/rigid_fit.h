// Least-squares rigid motion between corresponding point sets (Kabsch: SVD of the
// cross-covariance, reflection excluded).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace handscan {

struct RigidFit {
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();  // to ← from
  double rms_mm = 0;
  bool valid = false;  // at least 3 points, not all on a line
};

// `to[i] ≈ transform * from[i]`. Fewer than 3 points or a degenerate (collinear) set: invalid.
RigidFit fitRigid(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to);

}  // namespace handscan
