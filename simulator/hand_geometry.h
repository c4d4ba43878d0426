// The simulator's synthetic hand in its reference pose: segment frames, signed-distance
// primitives, blend pairs, joint limits and deformation amplitudes, read from
// simulator/data/hand-geometry.yaml. World coordinates in mm.
#pragma once

#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

namespace handscan::sim {

enum class ShapeType { kCone, kBox, kCylinder };

struct SegmentGeometry {
  std::string name;
  int parent = -1;
  Eigen::Isometry3d reference = Eigen::Isometry3d::Identity();  // world ← segment, pose 0
  ShapeType shape = ShapeType::kCone;
  // Cone: from the origin (radius r0) to `to` (radius r1), world coordinates.
  Eigen::Vector3d to = Eigen::Vector3d::Zero();
  double r0 = 0, r1 = 0;
  // Box: corners in the segment frame; cylinder: x0..x1 along the segment x, radii ry, rz.
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();
  double x0 = 0, x1 = 0, ry = 0, rz = 0, rounding = 0;
  double length = 0;          // extent along the segment x from its origin (mm)
  double half_thickness = 0;  // dorsal-palmar half thickness at the proximal joint (mm)
  double flex_max = 0;        // radians
  double abd_max = 0;         // radians
  double bulge = 0;           // mm at full flexion, flexor side
  double fold = 0;            // mm at full flexion, extensor side
  double joint_support = 0;   // mm: the deformation reaches this far from the joint along x
  bool is_tip = false;
};

struct BlendPair {
  int a = -1, b = -1;
  double k = 0;  // blend radius (mm)
  // Skinning across the pair: `axial` blends within a band across the child's joint plane
  // (parent–child pairs by default); otherwise by the difference of the primitive distances.
  bool axial = false;
};

// Immutable after load; safe to share read-only between threads.
class HandGeometry {
 public:
  static HandGeometry load(const std::filesystem::path& path);
  static std::filesystem::path defaultPath();

  const std::vector<SegmentGeometry>& segments() const { return segments_; }
  const std::vector<BlendPair>& blends() const { return blends_; }
  int segmentIndex(const std::string& name) const;
  // Segments whose skin blends with `segment` (its blend partners).
  const std::vector<int>& partners(int segment) const { return partners_[segment]; }
  double blendRadius(int a, int b) const;
  const BlendPair* blend(int a, int b) const;

  // Distance (mm, negative inside) from reference-pose point x to segment i's primitive.
  double primitiveDistance(int i, const Eigen::Vector3d& x) const;
  // The skin's signed-distance field in the reference pose (mm, negative inside).
  double field(const Eigen::Vector3d& x) const;
  Eigen::Vector3d fieldGradient(const Eigen::Vector3d& x) const;
  // Bounds of the reference-pose skin (mm), padded.
  Eigen::AlignedBox3d bounds(double pad) const;

 private:
  std::vector<SegmentGeometry> segments_;
  std::vector<BlendPair> blends_;
  std::vector<std::vector<int>> partners_;
  std::vector<int> unblended_;
};

}  // namespace handscan::sim
