// Where the skin's surface model (effects.h, SkinSurface) puts its detail on the synthetic hand:
// hairs rooted on the reference skin's back of the hand and proximal phalanges, creases across
// every joint's flexor side and wrinkles on its extensor side, melanin and sebum varying over the
// hand and lighter on the palm. Looked up by the reference-pose point a ray hits, so the detail
// moves with the skin. Formulae and sources: docs/sim.md, "Effects".
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "simulator/effects.h"
#include "simulator/skin.h"

namespace handscan::sim {

// Smooth value noise in [0, 1] of a point (trilinear interpolation of hashed lattice values at
// unit spacing): the renderer's albedo variation and this file's melanin and sebum.
float valueNoise(const Eigen::Vector3f& p);

// Immutable after construction; safe to share between threads.
class SkinDetail {
 public:
  SkinDetail(const SkinModel& skin, const SkinSurface& surface);

  const SkinSurface& surface() const { return surface_; }

  // The albedo (linear RGB) at reference-pose point p of the reference mesh's triangle `tri`
  // (p = (1 − u − v) a + u b + v c of its corners), from the renderer's `albedo` there:
  // melanin, then the creases, then the hairs, each seen over a pixel whose footprint on the
  // skin is footprint_mm (the hairs and the lines are averaged over it, so that one ray a pixel
  // does not alias them).
  Eigen::Vector3f albedo(int tri, float u, float v, const Eigen::Vector3f& p,
                         const Eigen::Vector3f& albedo, float footprint_mm) const;
  // The sebum layer's share there: SkinSurface::sebum · (0.6 … 1), half of it on the palm.
  float sebum(int tri, float u, float v) const;

  // The parts of albedo(), for tests and for docs/sim.md's figures.
  // The share of the pixel the hairs cover (before their opacity), in [0, 1]; 0 off the hairy
  // skin. A footprint beyond 0.5 mm counts as 0.5 mm.
  float hairCoverage(int tri, const Eigen::Vector3f& p, float footprint_mm) const;
  // The creases' darkening: the albedo is multiplied by 1 − this.
  float creaseDarkening(int tri, const Eigen::Vector3f& p, float footprint_mm) const;
  // Melanin's optical density (the albedo of channel c is multiplied by exp(−d · absorption_c)):
  // smooth fields, sampled at the vertices and interpolated.
  float melaninDensity(int tri, float u, float v) const;
  // 0 on the back of the hand … 1 on the palm's side, by the reference normal of `tri`.
  float palm(int tri) const { return palm_[tri]; }
  bool hairy(int tri) const { return hairy_[tri]; }
  size_t hairCount() const { return hairs_.size(); }
  double hairyAreaMm2() const { return hairy_area_mm2_; }
  double meanHairLengthMm() const;

 private:
  struct Hair {
    Eigen::Vector3f root, dir, normal;  // reference pose; dir along the skin, unit
    float length;
  };
  struct Joint {
    SegmentGeometry geometry;              // the child segment's
    Eigen::Isometry3d segment_from_world;  // its frame, reference pose
    int child = -1;
  };
  Eigen::Vector3i cellOf(const Eigen::Vector3f& p) const;
  size_t cellIndex(const Eigen::Vector3i& cell) const;
  // A per-vertex value at (u, v) of triangle `tri`.
  template <class T>
  T interpolate(const std::vector<T>& at_vertices, int tri, float u, float v) const;

  SkinSurface surface_;
  std::vector<Eigen::Vector3i> triangles_;
  std::vector<float> vertex_melanin_, vertex_sebum_;
  std::vector<Eigen::Vector3f> vertex_absorbed_;  // exp(−d · absorption) per channel, RGB
  std::vector<int> triangle_segment_;
  std::vector<float> palm_;
  std::vector<bool> hairy_;
  std::vector<Joint> joints_;
  // Per segment, the joints it is the child or the parent of.
  std::vector<std::vector<int>> segment_joints_;
  std::vector<Hair> hairs_;
  double hairy_area_mm2_ = 0;
  // The hairs by the cells they reach (the cells their bounds, grown by kHairReachMm, overlap):
  // a point looks in its own cell only.
  Eigen::Vector3f grid_origin_ = Eigen::Vector3f::Zero();
  Eigen::Vector3i grid_size_ = Eigen::Vector3i::Zero();
  std::vector<std::vector<int>> cells_;
};

}  // namespace handscan::sim
