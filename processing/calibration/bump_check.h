// The bumped-camera check: from an ordinary recording (the hand's markers), each camera's
// marker reprojection residuals against a calibration, to flag a camera that has moved since
// it was calibrated. Markers are triangulated by the rig; each camera is then scored on
// points triangulated without it (leave one out), so that a moved camera cannot pull the
// points towards itself. Nothing is recalibrated. docs/calibration.md.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "recording/recording.h"

namespace handscan::calib {

struct BumpOptions {
  int max_sets = 20;          // frame sets read, spread over the recording
  double gate_px = 15;        // first pass: the nearest detection, if twice as near as the next
  double narrow_gate_px = 2;  // second pass, around the predictions moved by the first offset
  double flag_px = 1.0;       // an offset larger than this flags the camera
  int min_matches = 10;       // fewer matched markers: the camera is not judged
};

struct CameraBump {
  std::string name;
  int matches = 0;
  Eigen::Vector2d offset_px = Eigen::Vector2d::Zero();  // per-axis median of detected − predicted
  double spread_px = 0;                                 // median distance from that offset
  bool judged = false;                                  // enough matches to say
  bool moved = false;
};

struct BumpReport {
  std::vector<CameraBump> cameras;  // rig order
  double rig_median_px = 0;         // median of the judged cameras' |offset|
  int sets = 0, markers = 0;
  std::vector<std::string> moved;  // names of the flagged cameras
};

BumpReport checkBumpedCameras(const store::Recording& recording, const RigCalibration& rig,
                              const BumpOptions& options = {},
                              const std::function<void(int, int)>& progress = {});

}  // namespace handscan::calib
