#include "processing/markers/rigid_fit.h"

#include <Eigen/SVD>
#include <cmath>

namespace handscan {

RigidFit fitRigid(const std::vector<Eigen::Vector3d>& from,
                  const std::vector<Eigen::Vector3d>& to) {
  RigidFit fit;
  const size_t n = from.size();
  if (n < 3 || to.size() != n) return fit;
  Eigen::Vector3d cf = Eigen::Vector3d::Zero(), ct = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    cf += from[i];
    ct += to[i];
  }
  cf /= static_cast<double>(n);
  ct /= static_cast<double>(n);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i)
    H += (from[i] - cf) * (to[i] - ct).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  // Collinear points leave the rotation about their line undetermined.
  const Eigen::Vector3d sv = svd.singularValues();
  if (sv(1) <= 1e-9 * std::max(1.0, sv(0))) return fit;
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
  fit.transform.linear() = R;
  fit.transform.translation() = ct - R * cf;
  double sum2 = 0;
  for (size_t i = 0; i < n; ++i)
    sum2 += (fit.transform * from[i] - to[i]).squaredNorm();
  fit.rms_mm = std::sqrt(sum2 / static_cast<double>(n));
  fit.valid = true;
  return fit;
}

}  // namespace handscan
