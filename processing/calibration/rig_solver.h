// Rig calibration from ChArUco observations: per-camera intrinsics, then all cameras and
// board poses in one bundle adjustment (Ceres), the world frame fixed by the board lying on
// the table. docs/calibration.md.
#pragma once

#include <Eigen/Geometry>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "processing/calibration/board.h"

namespace handscan::calib {

// One camera of the rig to calibrate: what a session or a clip says about it.
struct CameraSlot {
  std::string name;
  CameraRole role = CameraRole::kMarker;
  int width = 0, height = 0;
};

struct CalibrationObservations {
  BoardSpec board;
  std::vector<CameraSlot> cameras;
  // detections[frame_set][camera]; an empty detection = board not seen.
  std::vector<std::vector<BoardDetection>> detections;
  int table_frame_set = 0;
  // World ← "up" frame of the table board: x along the board's rows, z up out of the printed
  // side, origin at the board's corner of its frame (docs/calibration.md). Its rotation is
  // `tableUp()`; only the translation is the lab's choice.
  Eigen::Vector3d table_origin_mm = Eigen::Vector3d::Zero();
};

// Board frame → the table's up frame: x stays, y and z flip (z into the board becomes up).
Eigen::Matrix3d tableUp();

struct CalibrationOptions {
  int min_views = 6;              // a camera needs this many views of ≥ min_corners corners
  int min_corners = 8;            // corners for a view to count (spread over ≥ a square each way)
  double max_incidence_deg = 60;  // views of the board steeper than this are left out
  double max_rms_px = 0.3;        // a camera above is flagged
  // A camera whose predicted standard deviation (CameraQuality::sigma_*) exceeds either goal is
  // flagged with the views it would need (docs/calibration.md's goals).
  double max_sigma_center_mm = 0.2;
  double max_sigma_rotation_deg = 0.02;
  double outlier_px = 1.5;  // observations further off after the first solve are dropped
  bool fix_k3 = true;       // k3 stays 0 unless asked for (rarely observable)
  bool uncertainty = true;  // extrinsics' standard deviations (Ceres covariance)
  int threads = 0;          // 0: all cores
  // Called on the calling thread at the start and end of each stage (intrinsics, adjust,
  // uncertainty).
  std::function<void(const std::string& stage, int done, int total)> progress;
};

struct CameraQuality {
  std::string name;
  bool calibrated = false;
  std::string problem;            // why it was left out, or a warning; empty when fine
  int views = 0;                  // frame sets with ≥ min_corners corners, within max_incidence
  int steep_views = 0;            // views left out as steeper than max_incidence_deg
  int corners = 0;                // observations used
  int dropped = 0;                // observations dropped as outliers
  double rms_px = 0;              // reprojection RMS after the adjustment
  double coverage = 0;            // share of a 16 × 12 grid of the image with a corner
  cv::Mat coverage_map;           // CV_32S 12 × 16 corner counts
  double sigma_center_mm = 0;     // largest standard deviation of the camera centre
  double sigma_rotation_deg = 0;  // largest standard deviation of the orientation
};

struct CalibrationResult {
  RigCalibration rig;                  // the calibrated cameras (projector untouched: the caller's)
  std::vector<CameraQuality> cameras;  // every slot, in input order
  std::vector<int> frame_sets_used;    // frame sets whose board pose was solved
  std::map<int, Eigen::Isometry3d> world_from_board;  // and that pose, by frame set
  double rms_px = 0;
  int observations = 0;
  int dropped = 0;
  int iterations = 0;
  std::vector<std::string> warnings;
  bool complete() const;  // every slot calibrated
};

// Throws std::invalid_argument when nothing can be calibrated (no camera sees the table
// board, sizes missing); cameras that cannot be calibrated are reported in `cameras`.
CalibrationResult calibrateRig(const CalibrationObservations& observations,
                               const CalibrationOptions& options = {});

}  // namespace handscan::calib
