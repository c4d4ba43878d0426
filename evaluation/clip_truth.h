// A clip's ground truth (docs/sim.md) and the scores of the marker pipeline against it:
//   truth/markers.csv    pose,segment,marker,x,y,z            world mm
//   truth/segments.csv   pose,segment,qw,qx,qy,qz,tx,ty,tz    world_from_segment (mm)
//   truth/depth/pose_NNNN/<camera>.npy, truth/lit/pose_NNNN/<camera>.png   scanner views
// A session recorded from a clip shows pose `seq % poses` at trigger seq (the sim cameras).
#pragma once

#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "core/calibration.h"
#include "core/hand_model.h"
#include "processing/markers/marker_pipeline.h"

namespace handscan::sim {

struct ClipTruth {
  // (pose, segment, marker) → position, world mm.
  std::map<std::tuple<int, std::string, std::string>, Eigen::Vector3d> markers;
  // (pose, segment) → world_from_segment.
  std::map<std::pair<int, std::string>, Eigen::Isometry3d> segments;
};

// Whether `clip` has truth/markers.csv.
bool hasClipTruth(const std::filesystem::path& clip);
// Throws std::runtime_error "FILE: line N: COLUMN: expected a number (got 'X')" for bad rows.
ClipTruth loadClipTruth(const std::filesystem::path& clip);
std::filesystem::path truthDepthPath(const std::filesystem::path& clip, int pose,
                                     const std::string& camera);
std::filesystem::path truthLitPath(const std::filesystem::path& clip, int pose,
                                   const std::string& camera);
// truth/surface/pose_NNNN.ply: the deformed skin of pose `pose`.
std::filesystem::path truthSurfacePath(const std::filesystem::path& clip, int pose);

struct MarkerTruthSummary {
  double marker_rms_mm = 0, marker_max_mm = 0;  // labelled points against their truth marker
  size_t labelled = 0, labels_correct = 0, unlabelled = 0;
  size_t seen_by_2_cameras = 0, seen_by_2_reconstructed = 0;  // within 2 mm
  size_t valid_segments = 0, segments_expected = 0;
  double rotation_median_deg = 0, rotation_max_deg = 0, translation_median_mm = 0;
};

// Scores set after set of the marker pipeline against the truth.
// \context Not thread-safe.
class MarkerTruthScore {
 public:
  MarkerTruthScore(const ClipTruth& truth, const RigCalibration& rig, const HandModel& model)
      : truth_(truth), rig_(rig), model_(model) {}
  // One set showing `pose`; images[c] as given to the pipeline (empty: camera absent).
  void add(int pose, const MarkerFrame& frame, const std::vector<cv::Mat>& images);
  MarkerTruthSummary summary() const;

 private:
  const ClipTruth& truth_;
  const RigCalibration& rig_;
  const HandModel& model_;
  std::vector<double> err_mm_, rot_deg_, trans_mm_;
  size_t labelled_ = 0, correct_ = 0, unlabelled_ = 0, seen2_ = 0, seen2_found_ = 0,
         valid_segs_ = 0, sets_ = 0;
};

}  // namespace handscan::sim
