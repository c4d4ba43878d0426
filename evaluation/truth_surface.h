// How far a measured point lies from the surface a view's truth depth map describes: the
// reference for "decoded points more than 2 mm from truth". The depth at the same pixel is not
// that distance: where the ray grazes the surface, a point on the surface but a little beside
// its place differs from the truth depth there by many times its distance to the surface.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/calibration.h"
#include "core/npy.h"

namespace handscan::sim {

// The undistorted normalised ray (x/z, y/z) of every pixel of one camera, computed once.
class PixelRays {
 public:
  explicit PixelRays(const PinholeModel& camera);
  Eigen::Vector2d at(int u, int v) const {
    const auto& p = rays_.at<cv::Vec2f>(v, u);
    return {p[0], p[1]};
  }
  const PinholeModel& camera() const { return camera_; }

 private:
  PinholeModel camera_;
  cv::Mat rays_;  // CV_32FC2
};

struct TruthSurfaceOptions {
  // Neighbouring truth pixels form a triangle of the surface only where its corners lie this
  // close to each other (mm) and it faces the camera within this angle: a triangle across a
  // depth step is long and lies almost along the rays. There only the pixels' points count.
  double max_edge_mm = 4;
  double max_grazing_deg = 85;
};

// The truth surface of one view: z per pixel in the camera frame (mm), NaN where the view sees
// no hand. \context Cheap to construct; holds references to `rays` and `depth`.
class TruthSurface {
 public:
  TruthSurface(const PixelRays& rays, const FloatImage& depth, TruthSurfaceOptions options = {});

  // The distance (mm) from `point` (camera frame) to the nearest point of the surface, searched
  // among the truth pixels that could lie within `reach_mm` of it: exact below `reach_mm`, and
  // anything at or beyond it (+inf when the window holds no surface) means "at least that far".
  // `point` should lie on the ray of a pixel inside the image (a decoded pixel's point).
  double distance(const Eigen::Vector3d& point, double reach_mm) const;

 private:
  Eigen::Vector3d pointAt(int u, int v) const;

  const PixelRays& rays_;
  const FloatImage& depth_;
  TruthSurfaceOptions options_;
};

// The distance from `p` to the triangle (a, b, c) (Ericson, Real-Time Collision Detection, 5.1.5).
double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace handscan::sim
