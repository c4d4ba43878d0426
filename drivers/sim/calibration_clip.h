// Simulated calibration captures: a ChArUco board moved through the rig's volume, rendered by
// every camera (docs/calibration.md). Pose 0 is the board lying on the table, which sets the
// world frame; the others face the board towards each camera in turn with seeded variety.
#pragma once

#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "drivers/sim/clip.h"
#include "processing/calibration/board.h"

namespace handscan::sim {

struct CalibrationClipOptions {
  std::filesystem::path out;
  int poses = 80;
  int width = 1600;
  int height = 1200;
  int cameras = 39;
  uint64_t seed = 1;
  calib::BoardSpec board;
  PixelFormat format = PixelFormat::kBayerRG8;
  bool noise = true;
  bool defocus = true;
  bool force = false;
};

// The board lying printed side up on the table in pose 0, as placed by the simulated clips:
// world ← board. Its "up" frame (x along the board's rows, y = world y, z up) is the world's
// axes; `tableOrigin()` is the board corner at the origin of its frame, in world coordinates.
Eigen::Isometry3d tableBoardPose(const calib::BoardSpec& board);

// World ← board of pose `k` of a calibration clip (k = 0: the table).
Eigen::Isometry3d calibrationBoardPose(const RigCalibration& rig, const calib::BoardSpec& board,
                                       int k, uint64_t seed);

// Renders what `camera` records of the board at `world_from_board` (CV_8U BayerRG8 or CV_8UC3).
cv::Mat renderBoardView(const PinholeModel& camera, const calib::CharucoBoard& board,
                        const cv::Mat& texture, double texture_px_per_mm,
                        const Eigen::Isometry3d& world_from_board, const RenderOptions& options);

// Writes frames/pose_NNNN/<camera>.png, target.yaml (the board and the table placement),
// clip.yaml, rig.yaml (the nominal rig: names, roles, sizes; its geometry is not the true one),
// truth/rig.yaml and truth/board_poses.csv.
ClipSummary generateCalibrationClip(const CalibrationClipOptions& options,
                                    const std::function<void(const ClipProgress&)>& progress = {});

}  // namespace handscan::sim
