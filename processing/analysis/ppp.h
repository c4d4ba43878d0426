// Segment shapes by PPP intersection (the paper's [5], section 2.1).
//
// Every observed point of every pose is registered into the frames of the segments it may belong
// to by those segments' rigid motions in that pose. A candidate point of segment k is carved away
// when, in some other pose, it lies in the space a scanner camera saw through: in front of the
// surface that camera observed along the pixel's ray (inside that view's Pinhole-to-Projection
// Pyramid) by more than a noise margin. What survives every pose is segment k's shape.
//
// Intersection makes each shape the smallest envelope of what was observed: where the skin
// deforms, the innermost surface of all poses survives, so the deformation measured against it
// is one-sided (the paper's Fig. 5). A shape is made of observed points only: a side no pose
// showed to a lit scanner is a hole in the shape, never an uncarved bulk.
//
// Robustness, each a documented option:
//  * candidates are consolidated in cells of `voxel_mm` (segment frame); a cell observed in fewer
//    than `min_support` poses is not a candidate (a decoding outlier behind the surface is seen
//    once, where no carving can reach it);
//  * the observed depth of a view at a point's pixel is the minimum over a `window_px` square, and
//    a window touching a pixel without depth does not carve: at silhouettes and occlusion edges a
//    point on the surface projects, within a pixel, beside it;
//  * a point is carved only when `min_votes` views (of any poses) see through it by `margin_mm`:
//    one bad pose (a decoding error, a poor rigid fit) does not carve the true surface.
// Assignment: an observed point is a candidate of the segment whose bone (origin to each child's
// origin, or along x past its markers for a tip) is nearest in that pose, and of every segment
// whose bone lies within `assign_slack_mm` of that: near joints carving decides.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/calibration.h"
#include "processing/analysis/study.h"

namespace handscan {

// The cell of `voxel` mm containing p, and its key in a hash map: exact (21 bits an axis) for
// cells within ±2^20 of the origin.
Eigen::Vector3i cellOf(const Eigen::Vector3d& p, double voxel);
uint64_t cellKey(const Eigen::Vector3i& cell);
inline uint64_t cellKey(const Eigen::Vector3d& p, double voxel) {
  return cellKey(cellOf(p, voxel));
}

struct CarveOptions {
  double voxel_mm = 0.5;
  double margin_mm = 1.0;
  int window_px = 3;
  int min_votes = 2;
  int min_support = 2;
  double assign_slack_mm = 4.0;
  int step_px = 2;  // observed points: every step_px-th pixel of each range image
};

// One segment's bones, in its own frame: segments from `from` to `to` (mm).
struct SegmentBones {
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> bones;
  double distance(const Eigen::Vector3d& local) const;
};
// From the reference pose's motions (children's origins) and the model's markers.
std::vector<SegmentBones> segmentBones(const HandModel& model,
                                       const std::vector<std::optional<Eigen::Isometry3d>>& ref);

struct SegmentShape {
  std::string name;
  std::vector<Eigen::Vector3f> points;   // segment frame, mm
  std::vector<Eigen::Vector3f> normals;  // unit, outwards (towards the cameras that saw it)
  std::vector<uint16_t> support;         // poses that observed the point's cell
  size_t candidates = 0;                 // cells observed in min_support poses
  size_t carved = 0;
  size_t observations = 0;  // observed points registered to the segment
};

// An observed point of one view, world mm, with its normal towards the camera.
struct ObservedPoint {
  Eigen::Vector3f position;
  Eigen::Vector3f normal;
};

// The observed points of a view: every `step` pixels with depth whose neighbours `step` away on
// both axes have depth too and form no step (a depth jump beyond 8 pixels' worth of slope).
std::vector<ObservedPoint> observedPoints(const CameraCalibration& camera, const FloatImage& depth,
                                          int step);

struct CarverRayGrid;

// \context Not thread-safe; uses oneTBB inside. Two passes over the poses: observe() every pose,
// then candidates(), then carve() every pose, then shapes().
class ShapeCarver {
 public:
  ShapeCarver(const RigCalibration& rig, const HandModel& model, std::vector<SegmentBones> bones,
              CarveOptions options = {});
  ~ShapeCarver();

  void observe(int pose, const std::vector<std::optional<Eigen::Isometry3d>>& world_from_segment,
               const std::vector<StudyView>& views);
  // Consolidates the observed cells into candidates; returns their number.
  size_t candidates();
  void carve(const std::vector<std::optional<Eigen::Isometry3d>>& world_from_segment,
             const std::vector<StudyView>& views);
  std::vector<SegmentShape> shapes() const;

 private:
  struct Cell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    uint32_t count = 0;
    int32_t last_pose = -1;
    uint16_t poses = 0;
  };
  struct Segment {
    std::unordered_map<uint64_t, Cell> cells;
    std::vector<Eigen::Vector3f> points, normals;
    std::vector<uint16_t> support;
    std::vector<uint16_t> votes;
    size_t observations = 0;
  };
  const CarverRayGrid& grid(int camera) const;

  const RigCalibration& rig_;                                // borrowed for the carver's life
  const HandModel& model_;                                   // borrowed for the carver's life
  std::vector<std::shared_ptr<const CarverRayGrid>> grids_;  // per rig camera; scanners only
  std::vector<SegmentBones> bones_;
  CarveOptions options_;
  std::vector<Segment> segments_;
};

}  // namespace handscan
