// Internal to processing/calibration: a rigid pose as Ceres parameter blocks, and the standard
// deviations of a pose's centre and orientation from its covariance.
#pragma once

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>

namespace handscan::calib::detail {

struct Pose {
  std::array<double, 4> q{1, 0, 0, 0};  // Ceres order (w, x, y, z), target ← source
  std::array<double, 3> t{0, 0, 0};

  static Pose from(const Eigen::Isometry3d& T) {
    Pose p;
    const Eigen::Quaterniond q(T.linear());
    p.q = {q.w(), q.x(), q.y(), q.z()};
    p.t = {T.translation().x(), T.translation().y(), T.translation().z()};
    return p;
  }
  Eigen::Isometry3d iso() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
    return T;
  }
};

inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

inline double largestSigma(const Eigen::Matrix3d& cov) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  return std::sqrt(std::max(es.eigenvalues().maxCoeff(), 0.0));
}

// The covariance of the centre C = −Rᵀt of a device ← world pose `T`, from the covariance
// blocks of its Ceres quaternion tangent δ and its translation: C moves by −2Rᵀ[t]× δ − Rᵀ dt.
inline Eigen::Matrix3d centerCovariance(const Eigen::Isometry3d& T, const Eigen::Matrix3d& Sqq,
                                        const Eigen::Matrix3d& Sqt, const Eigen::Matrix3d& Stt) {
  const Eigen::Matrix3d Jq = -2 * T.linear().transpose() * skew(T.translation());
  const Eigen::Matrix3d Jt = -T.linear().transpose();
  return Jq * Sqq * Jq.transpose() + Jq * Sqt * Jt.transpose() +
         Jt * Sqt.transpose() * Jq.transpose() + Jt * Stt * Jt.transpose();
}

// Largest standard deviations of the centre (mm) and of the orientation (degrees; Ceres'
// quaternion tangent δ turns by 2|δ|), the covariance scaled by `variance`.
inline void poseSigmas(const Eigen::Isometry3d& T, const Eigen::Matrix3d& Sqq,
                       const Eigen::Matrix3d& Sqt, const Eigen::Matrix3d& Stt, double variance,
                       double* sigma_center_mm, double* sigma_rotation_deg) {
  *sigma_center_mm = largestSigma(variance * centerCovariance(T, Sqq, Sqt, Stt));
  *sigma_rotation_deg = 2 * largestSigma(variance * Sqq) * 180.0 / M_PI;
}

}  // namespace handscan::calib::detail
