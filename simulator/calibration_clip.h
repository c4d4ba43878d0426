// Simulated calibration captures: a ChArUco board moved through the rig's volume, rendered by
// every camera (docs/calibration.md). Pose 0 is the board lying on the table, which sets the
// world frame; the others face the board towards each camera in turn with seeded variety. Then
// the projector's poses: the board facing the projector, held still for two frame sets, the
// first in the room's light, the second lit by the projector's pattern in a dim room.
#pragma once

#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "processing/calibration/board.h"
#include "processing/oneshot/pattern/stripe_pattern.h"
#include "simulator/clip.h"

namespace handscan::sim {

// The physical models (PhysicalModels) that apply to a printed board held still: the lens (its
// thin prism included), the sensor and the projector as built; the skin's (scatter,
// deformation), the room's light (the board clips light their own) and motion do not.
struct CalibrationClipOptions : PhysicalModels {
  std::filesystem::path out;
  int poses = 80;            // board poses for the cameras, the table's included
  int projector_poses = 12;  // board poses for the projector, two frame sets each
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

// The projector as the lab knows it before calibrating: `p` moved by up to 3 mm and turned by
// up to 0.5°, fx (= fy) off by up to 1.5 %, the principal point by up to 8 px, no distortion.
PinholeModel nominalProjector(PinholeModel p, uint64_t seed);

// World ← board of the projector's pose `j`: facing the projector, tilted by up to 35°, spread
// over its light and the volume's depth.
Eigen::Isometry3d projectorBoardPose(const RigCalibration& rig, const calib::BoardSpec& board,
                                     int j, uint64_t seed);

struct BoardLighting {
  bool room = true;                         // the room's light (false: dim, the projector's turn)
  const PinholeModel* projector = nullptr;  // set: the board is lit by the projector's pattern
  const StripePattern* pattern = nullptr;
  const ProjectedPattern* projected = nullptr;  // set: the pattern through the projector as built
};

// Renders what `camera` records of the board at `world_from_board` (CV_8U BayerRG8 or CV_8UC3):
// the squares and the white margin around them.
cv::Mat renderBoardView(const PinholeModel& camera, const calib::CharucoBoard& board,
                        const cv::Mat& texture, double texture_px_per_mm,
                        const Eigen::Isometry3d& world_from_board, const RenderOptions& options,
                        const BoardLighting& light = {});

// Writes frames/pose_NNNN/<camera>.png, target.yaml (the board and the table placement),
// clip.yaml (`projector_lit`: the poses lit by the projector), rig.yaml (the nominal rig: names,
// roles, sizes; its geometry, the projector's too, is not the true one), truth/rig.yaml and
// truth/board_poses.csv (every pose, the projector's twice).
ClipSummary generateCalibrationClip(const CalibrationClipOptions& options,
                                    const std::function<void(const ClipProgress&)>& progress = {});

}  // namespace handscan::sim
