#include "processing/calibration/rig_compare.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/rigid.h"
#include "processing/calibration/statistics.h"

namespace handscan::calib {
namespace {
using detail::median;

// a's device moved by b_from_a, compared with b's.
DeviceDifference difference(const PinholeModel& a, const PinholeModel& b,
                            const Eigen::Isometry3d& b_from_a, const Eigen::Vector3d& volume) {
  PinholeModel moved = a;  // x_c = R_a x_a = R_a (T⁻¹ x_b)
  const Eigen::Isometry3d inv = b_from_a.inverse();
  moved.R = a.R * inv.linear();
  moved.t = a.R * inv.translation() + a.t;
  DeviceDifference d;
  const Eigen::Vector3d dc = moved.center() - b.center();
  const Eigen::Vector3d y = b.R.row(1).transpose();
  d.center_mm = dc.norm();
  d.center_along_mm = std::abs(dc.dot(y));
  d.center_across_mm = (dc - dc.dot(y) * y).norm();
  const Eigen::AngleAxisd rel(moved.R * b.R.transpose());
  d.rotation_deg = std::abs(rel.angle()) * kRadToDeg;
  d.focal_px = std::max(std::abs(a.K(0, 0) - b.K(0, 0)), std::abs(a.K(1, 1) - b.K(1, 1)));
  d.principal_px = std::hypot(a.K(0, 2) - b.K(0, 2), a.K(1, 2) - b.K(1, 2));
  for (int i = -4; i <= 4; ++i)
    for (int j = -4; j <= 4; ++j)
      for (int k = -4; k <= 4; ++k) {
        const Eigen::Vector3d p = volume + 22.5 * Eigen::Vector3d(i, j, k);
        const auto pa = moved.project(p), pb = b.project(p);
        if (!pa || !pb) continue;
        d.reprojection_px = std::max(d.reprojection_px, (*pa - *pb).norm());
        d.column_px = std::max(d.column_px, std::abs(pa->x() - pb->x()));
      }
  return d;
}

}  // namespace

RigDifference compareRigs(const RigCalibration& a, const RigCalibration& b, bool align,
                          const Eigen::Vector3d& volume) {
  RigDifference r;
  std::vector<std::pair<size_t, size_t>> pairs;
  for (size_t i = 0; i < b.cameras.size(); ++i) {
    const int j = a.cameraIndex(b.cameras[i].name);
    if (j < 0)
      r.missing.push_back(b.cameras[i].name);
    else
      pairs.emplace_back(static_cast<size_t>(j), i);
  }
  std::sort(pairs.begin(), pairs.end());
  if (align && pairs.size() >= 3) {
    Eigen::Matrix3Xd src(3, static_cast<Eigen::Index>(pairs.size())), dst = src;
    for (size_t k = 0; k < pairs.size(); ++k) {
      src.col(static_cast<Eigen::Index>(k)) = a.cameras[pairs[k].first].center();
      dst.col(static_cast<Eigen::Index>(k)) = b.cameras[pairs[k].second].center();
    }
    r.b_from_a.matrix() = Eigen::umeyama(src, dst, false);
  }
  std::vector<double> centers, rotations;
  for (const auto& [ia, ib] : pairs) {
    DeviceDifference d = difference(a.cameras[ia], b.cameras[ib], r.b_from_a, volume);
    d.name = a.cameras[ia].name;
    r.worst_center_mm = std::max(r.worst_center_mm, d.center_mm);
    r.worst_rotation_deg = std::max(r.worst_rotation_deg, d.rotation_deg);
    r.worst_reprojection_px = std::max(r.worst_reprojection_px, d.reprojection_px);
    centers.push_back(d.center_mm);
    rotations.push_back(d.rotation_deg);
    r.cameras.push_back(d);
  }
  r.median_center_mm = median(centers);
  r.median_rotation_deg = median(rotations);
  r.projector = difference(a.projector, b.projector, r.b_from_a, volume);
  r.projector.name = "projector";
  return r;
}

}  // namespace handscan::calib
