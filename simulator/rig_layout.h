// The simulated rig: cameras on a dome around the measuring volume and one projector.
#pragma once

#include <cstdint>

#include "core/calibration.h"

namespace handscan::sim {

// The hand's centre in the reference pose (mm): the dome and the projector aim here.
inline const Eigen::Vector3d kVolumeCenter(-15, 0, 0);

struct RigOptions {
  int cameras = 39;
  int scanners = 10;  // cameras that see the projector pattern well
  int width = 1600;
  int height = 1200;
  double distance_mm = 520;  // camera centres from the volume centre
  bool distortion = true;
  uint64_t seed = 1;
  int projector_width = 1280;
  int projector_height = 800;
};

// Deterministic for a given seed. Cameras are named cam_00, cam_01, … in dome order.
RigCalibration makeRig(const RigOptions& options);

// A camera at `center` looking at `target`, OpenCV axes (y down, roll about z in radians).
PinholeModel lookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target,
                    const Eigen::Vector3d& up, double roll = 0);

}  // namespace handscan::sim
