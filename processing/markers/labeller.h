// Labelling of reconstructed markers and the rigid motion of each hand segment.
//
// Segments are solved parents first. A segment starts from its last transform carried along by
// its parent's motion (or, in the first frame, the reference layout of hand.yaml moved onto the
// observed markers), takes the observed markers nearest to where its own should be, and is
// fitted (Kabsch) to them. When that fails — a first frame away from the reference pose, a
// fast finger, a segment back from occlusion — the segment's markers are searched around the
// joint its parent places: each marker keeps its distance from the joint centre, so only points
// on that sphere are candidates, and the assignment with the smallest fit residual (the joint
// centre included as a fifth point) wins. A marker that fits no segment stays unlabelled; a
// segment with fewer than 3 labelled markers is invalid.
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "core/hand_model.h"
#include "processing/markers/triangulate.h"

namespace handscan {

struct LabelOptions {
  double gate_mm = 5.0;              // predicted marker to observed point
  double radial_tolerance_mm = 3.0;  // joint search: | |p − J| − |m| |
  double max_rms_mm = 1.5;           // worse segment fits are rejected
  double marker_tolerance_mm = 1.0;  // each labelled marker within this of its fitted position
  double first_gate_mm = 40.0;       // first frame: the reference layout's initial ICP gate
};

struct SegmentMotion {
  Eigen::Isometry3d world_from_segment = Eigen::Isometry3d::Identity();
  double rms_mm = 0;
  int markers = 0;     // labelled markers used
  bool valid = false;  // ≥ 3 markers and a fit within max_rms_mm
};

struct Labelling {
  std::vector<int> segment;  // per input marker: segment index, or -1 (unlabelled)
  std::vector<int> marker;   // per input marker: index in the segment's markers, or -1
  std::vector<SegmentMotion> segments;
};

class Labeller {
 public:
  // Throws HandModelError when the model has no reference pose.
  explicit Labeller(HandModel model, LabelOptions options = {});

  // \context Stateful (the previous frame seeds the next): one thread, frames in order.
  Labelling label(const std::vector<Marker3D>& markers);
  // Where every model marker is expected in the next frame (segments known so far), for
  // the triangulator's tracking; empty before the first frame.
  std::vector<Eigen::Vector3d> predictedMarkers() const;
  void reset() { have_previous_ = false; }
  const HandModel& model() const { return model_; }

 private:
  bool fitPredicted(int s, const Eigen::Isometry3d& guess, const std::vector<Eigen::Vector3d>& obs,
                    std::vector<char>& used, Labelling& out);
  bool searchAroundJoint(int s, const Eigen::Vector3d& joint,
                         const std::vector<Eigen::Vector3d>& obs, std::vector<char>& used,
                         Labelling& out);
  bool searchRigid(int s, const std::vector<Eigen::Vector3d>& obs, std::vector<char>& used,
                   Labelling& out);
  Eigen::Isometry3d firstFrameLayout(const std::vector<Eigen::Vector3d>& obs) const;

  HandModel model_;
  LabelOptions options_;
  std::vector<Eigen::Isometry3d> parent_from_child_;  // reference pose
  std::vector<SegmentMotion> previous_;
  bool have_previous_ = false;
};

}  // namespace handscan
