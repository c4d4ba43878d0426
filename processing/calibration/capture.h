// A calibration capture read from a recording (a simulated clip or a recorded session): the
// target it shows and the board corners every camera saw in every frame set.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "processing/calibration/rig_solver.h"
#include "recording/recording.h"

namespace handscan::calib {

// target.yaml: the board and where the table board lies (docs/calibration.md).
struct CalibrationTarget {
  BoardSpec board;
  int table_frame_set = 0;
  Eigen::Vector3d table_origin_mm = Eigen::Vector3d::Zero();
};

// Throws BoardSpecError naming the file and the field.
CalibrationTarget loadTarget(const std::filesystem::path& yaml);

// The target a recording names: its target.yaml (a simulated clip), or a session's manifest
// metadata `board` (handscanctl session start --purpose calibration --meta board=SPEC), with
// optional `table_set` and `table_origin_mm` ("x,y,z"). Nothing when it names none.
std::optional<CalibrationTarget> recordingTarget(const store::Recording& recording);

// Detects the board in every set with frames, cameras in parallel. Camera names, roles and
// sizes come from the recording's calibration file when it has one (its geometry is not used);
// the sizes must match the images. `progress(done, total)` after each set.
CalibrationObservations detectObservations(const store::Recording& recording,
                                           const CalibrationTarget& target,
                                           const std::function<void(int, int)>& progress = {},
                                           std::vector<std::string>* problems = nullptr);

// A frame as the board detector wants it: CV_8U grey from BayerRG8, Mono8 or BGR.
cv::Mat toGray(const cv::Mat& frame);

}  // namespace handscan::calib
