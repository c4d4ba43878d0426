// Multi-view triangulation of marker detections with lens distortion.
//
// Correspondences come from two sources. Tracking: each marker of the previous frame set, moved
// by its velocity, is projected into every camera and takes the nearest unused detection inside
// a gate. Search (first frame, markers lost, detections left over): for each camera and its
// nearest neighbours on the dome, detection pairs that agree with the epipolar geometry are
// triangulated and kept when enough other cameras see a detection where the point projects.
// Every point is solved linearly (DLT on undistorted normalised coordinates) and refined by
// Gauss–Newton on the pixel reprojection error through the full distortion model; views whose
// residual exceeds the outlier gate are dropped and the point is solved again.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/calibration.h"
#include "processing/markers/detect.h"

namespace handscan {

struct Marker3D {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();    // world, mm
  double residual_px = 0;                                // RMS reprojection error over its views
  std::vector<std::pair<int, int>> views;                // (camera, detection index)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // mm², from the Gauss–Newton normal
                                                         // equations and the residual
  int track = -1;  // index of the previous frame's marker it continues, -1 when new
};

// Least-squares point from rays: the DLT of the views' undistorted normalised coordinates.
// `cameras[k]` sees the point at pixel `pixels[k]`.
Eigen::Vector3d triangulateLinear(const std::vector<const PinholeModel*>& cameras,
                                  const std::vector<Eigen::Vector2d>& pixels);
// Refines `x` by Gauss–Newton on the pixel reprojection error (with distortion). Returns the
// RMS residual in pixels; fills the covariance when asked.
double refinePoint(const std::vector<const PinholeModel*>& cameras,
                   const std::vector<Eigen::Vector2d>& pixels, Eigen::Vector3d* x,
                   Eigen::Matrix3d* covariance = nullptr);

struct TriangulateOptions {
  double epipolar_px = 2.0;    // pair search: distance of a detection from the epipolar line
  double support_px = 1.5;     // a third camera supports a point within this distance
  int min_views = 3;           // views to keep a point: two rays always nearly meet somewhere
  int search_min_views = 3;    // views a point found by search needs (pairs can be wrong)
  double outlier_px = 1.5;     // views farther than this after refinement are dropped
  double track_gate_px = 6.0;  // tracking: detection within this of the prediction
  int neighbours = 6;          // cameras paired with each camera in the search
  double merge_mm = 2.5;       // two points closer than this are one marker (disks are 4 mm)
  // A disk seen nearly edge-on (its blob's minor / major axis below this) is often partly hidden
  // by the curved skin it sits on, and its centroid slides along the line it has become: such
  // views are left out of a point that min_views rounder views see.
  double edge_on_roundness = 0.35;
  double min_depth_mm = 100;  // a point must lie in front of every camera it uses, this far
  double max_depth_mm = 2000;
};

class Triangulator {
 public:
  Triangulator(const RigCalibration& rig, TriangulateOptions options = {});

  // `detections[c]` for camera c of the rig (empty where a camera delivered nothing).
  // `previous` (the last frame set's markers, with `velocity` per marker, may be empty) seeds
  // tracking. Each detection is used by at most one marker.
  std::vector<Marker3D> solve(const std::vector<std::vector<Blob2D>>& detections,
                              const std::vector<Eigen::Vector3d>& predicted = {}) const;

  const RigCalibration& rig() const { return rig_; }

 private:
  bool accept(std::vector<std::pair<int, int>> views,
              const std::vector<std::vector<Blob2D>>& detections, Marker3D* out) const;

  RigCalibration rig_;
  TriangulateOptions options_;
  std::vector<std::vector<int>> neighbours_;  // per camera, nearest cameras by viewing direction
  std::vector<std::vector<Eigen::Matrix3d>> essential_;  // [a][b]: x_b^T E x_a = 0 (normalised)
};

}  // namespace handscan
