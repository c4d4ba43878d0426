// Rigid transforms: Eigen::Isometry3d, Hamilton quaternions stored (w, x, y, z) with w >= 0.
#pragma once

#include <Eigen/Geometry>
#include <cmath>

namespace handscan {

inline constexpr double kDeg = M_PI / 180.0;       // a degree, in radians
inline constexpr double kRadToDeg = 180.0 / M_PI;  // a radian, in degrees

// The canonical sign: w >= 0 (q and -q are the same rotation).
inline Eigen::Quaterniond canonical(Eigen::Quaterniond q) {
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return q;
}

// Angle in degrees between two rotations.
inline double rotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::AngleAxisd d(a.transpose() * b);
  return std::abs(d.angle()) * 180.0 / M_PI;
}

}  // namespace handscan
