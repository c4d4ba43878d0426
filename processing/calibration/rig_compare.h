// Two calibrations of the same rig side by side: how far apart each camera's centre,
// orientation and intrinsics are, optionally after the rigid motion that best aligns the
// camera centres (Eigen's umeyama, no scale). The simulator's truth is one side in the tests.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/calibration.h"

namespace handscan::calib {

struct DeviceDifference {
  std::string name;
  double center_mm = 0;
  double rotation_deg = 0;
  double focal_px = 0;      // largest of |Δfx|, |Δfy|
  double principal_px = 0;  // |Δ(cx, cy)|
  // Largest pixel distance between where the two calibrations project points of the volume
  // (a 9³ grid of ±90 mm around `volume_center`), after the alignment.
  double reprojection_px = 0;
  // The centre's difference along b's y axis (for the projector: its stripes, which no stripe
  // measures) and across it; the largest column difference over the volume (what the one-shot
  // decoder's light surfaces depend on).
  double center_along_mm = 0, center_across_mm = 0;
  double column_px = 0;
};

struct RigDifference {
  Eigen::Isometry3d b_from_a = Eigen::Isometry3d::Identity();  // the alignment applied to a
  std::vector<DeviceDifference> cameras;  // cameras of a that b has too, in a's order
  std::vector<std::string> missing;       // cameras of b absent from a
  DeviceDifference projector;
  double worst_center_mm = 0, worst_rotation_deg = 0, worst_reprojection_px = 0;
  double median_center_mm = 0, median_rotation_deg = 0;
};

RigDifference compareRigs(const RigCalibration& a, const RigCalibration& b, bool align,
                          const Eigen::Vector3d& volume_center = Eigen::Vector3d(-15, 0, 0));

}  // namespace handscan::calib
