// A study: what the analysis reads — the rig, the hand model, and per pose the segments' rigid
// motions, the markers and the scanner views' range images. Pose 0 of a study is its reference
// pose (the paper's first frame).
//
// Two sources give one: a folder written by `handscan process` (openProcessedStudy: range
// images, segments.csv, markers.csv and the rig.yaml/hand.yaml it copies), and a simulated
// clip's truth (evaluation/analysis_truth.h), so the method can be judged apart from the
// measurement. Range images are read pose by pose, when a stage asks for them: a study of
// thousands of poses does not fit in memory.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "core/hand_model.h"
#include "core/npy.h"
#include "processing/analysis/pose_params.h"

namespace handscan {

class StudyError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct StudyView {
  int camera = -1;   // rig index of a scanner camera
  FloatImage depth;  // z in the camera frame (mm), NaN where not decoded / no surface
};

struct StudyPose {
  int64_t seq = 0;  // the set's seq (a clip's pose index)
  // World ← segment, per segment of the model; empty where the motion is not known (invalid).
  std::vector<std::optional<Eigen::Isometry3d>> world_from_segment;
  SegmentMarkers markers;  // [segment][marker], world mm, NaN where not seen
};

struct Study {
  std::string source;  // what it was read from, for reports
  RigCalibration rig;
  HandModel model;
  std::vector<StudyPose> poses;
  // Reads pose i's scanner views. \context Called from one thread at a time.
  std::function<std::vector<StudyView>(size_t pose)> load_views;

  std::vector<int> scannerCameras() const;
};

// Reads a `handscan process` output folder: DIR/rig.yaml, DIR/hand.yaml, DIR/segments.csv,
// DIR/markers.csv and DIR/range/set_NNNNNN/<camera>.npy. The poses are the sets with range
// images, in seq order. Throws StudyError naming the file, line and field on bad input.
Study openProcessedStudy(const std::filesystem::path& dir);

// A pose with no motion and no marker (NaN) for every segment of `model`.
StudyPose blankPose(const HandModel& model, int64_t seq);
class CsvTable;
// Rows `POSE,segment,qw,qx,qy,qz,tx,ty,tz[,valid]` (world ← segment; `valid` 0: no motion) and
// `POSE,segment,marker,x,y,z` (empty x or segment '-': not a marker) into the poses `pose_of`
// gives for a pose number (null: not in the study). Throws StudyError naming file, line, column.
void readSegmentMotions(const CsvTable& table, const std::string& pose_column,
                        const HandModel& model, const std::function<StudyPose*(int64_t)>& pose_of);
void readSegmentMarkers(const CsvTable& table, const std::string& pose_column,
                        const HandModel& model, const std::function<StudyPose*(int64_t)>& pose_of);

// A header-indexed CSV reader for the analysis' inputs: rows() calls `row` with a lookup of the
// named columns. Errors name the file, the line and the column.
class CsvTable {
 public:
  explicit CsvTable(const std::filesystem::path& path);
  size_t column(const std::string& name) const;  // throws when the header lacks it
  bool has(const std::string& name) const;
  size_t rows() const { return cells_.size(); }
  const std::string& cell(size_t row, size_t column) const { return cells_[row][column]; }
  bool empty(size_t row, size_t column) const { return cells_[row][column].empty(); }
  double number(size_t row, size_t column) const;
  std::string where(size_t row, size_t column) const;  // "FILE: line N: COLUMN"

 private:
  std::filesystem::path path_;
  std::vector<std::string> header_;
  std::vector<std::vector<std::string>> cells_;
  std::vector<size_t> lines_;
};

}  // namespace handscan
