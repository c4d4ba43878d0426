// The synthetic skin: a closed mesh of the reference-pose hand, skinned to the segments, with
// a known pose-dependent non-rigid deformation (the ground truth of the analysis), and the
// markers glued to the rigid middle of each segment. Formula: docs/sim.md.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/hand_model.h"
#include "core/mesh.h"
#include "simulator/hand_geometry.h"
#include "simulator/motion.h"
#include "simulator/renderer.h"

namespace handscan::sim {

struct SkinOptions {
  double voxel_mm = 1.0;       // meshing resolution; detail level 2 (default)
  double marker_radius = 2.0;  // mm
  double marker_lift = 0.2;    // mm: the marker film's thickness above the skin
  // Every joint's bulge and fold times this, the summed displacement clamped at ±this
  // (SkinDeformation, effects.h).
  double deformation_scale = 1.0;
  double deformation_limit_mm = 5.0;
};
// Detail levels 1..4 → voxel size (mm): 1.5, 1.0, 0.7, 0.5.
double voxelForDetail(int level);

// 0 below e0, 1 above e1, Hermite's smooth step between.
double smoothstep(double e0, double e1, double x);

// Where a point lies about the joint of segment `child` (the point in the child's reference
// frame, mm): `lateral` 1 within 1.3 half thicknesses of a cone's axis, falling to 0 at 2 (1 on
// a box); `flexor` and `extensor` how far it is on the palm's and on the back's side (a smooth
// step over 0.1–0.7 of the side). The skin bulges and folds there (docs/sim.md), and the surface
// model draws its creases and wrinkles there (skin_detail.h).
struct JointSides {
  double lateral = 1, flexor = 0, extensor = 0;
};
JointSides jointSides(const SegmentGeometry& child, const Eigen::Vector3d& local);

struct SimMarker {
  int segment = -1;
  std::string name;                    // e.g. "M2_3"
  Eigen::Vector3d reference_position;  // world, pose 0: the disk centre, on the skin (mm)
  Eigen::Vector3d reference_normal;
  Eigen::Vector3d local_position;  // in the segment frame (mm)
};

struct PosedSkin {
  TriangleMesh mesh;                     // world coordinates (mm)
  std::vector<Eigen::Vector3f> normals;  // per vertex, outward unit
  std::vector<float> deform_mm;          // the formula's displacement along the normal (signed)
  std::vector<float> nonrigid_mm;        // distance from where the vertex's own segment's rigid
                                         // motion alone would put it
};

// Immutable after build; pose() is thread-safe.
class SkinModel {
 public:
  SkinModel(const HandGeometry& hand, const SkinOptions& options);

  const HandGeometry& hand() const { return hand_; }
  const SkinOptions& options() const { return options_; }
  const TriangleMesh& reference() const { return reference_; }
  const std::vector<int>& vertexSegment() const { return vertex_segment_; }
  const std::vector<SimMarker>& markers() const { return markers_; }
  // Indices into markers() of segment s's markers.
  const std::vector<int>& segmentMarkers(int s) const { return segment_markers_[s]; }

  PosedSkin pose(const HandPose& pose) const;
  // The HandModel with marker layouts, as written to hand.yaml.
  HandModel handModel() const;
  // The marker disks where `pose` puts them (world, mm), for the renderer.
  std::vector<MarkerDisk> markerDisks(const HandPose& pose) const;

 private:
  struct Influence {
    std::array<int, 3> segment{-1, -1, -1};
    std::array<float, 3> weight{0, 0, 0};
  };
  struct JointTerm {
    int vertex;
    int joint;       // the child segment of the joint
    float bulge_mm;  // displacement at full flexion (positive outwards)
  };
  Influence influenceAt(const Eigen::Vector3d& x) const;
  void jointTermsAt(const Eigen::Vector3d& x, int primary, int vertex,
                    std::vector<JointTerm>& out) const;
  // True when a skin point at x (reference pose) would move rigidly with `segment`.
  bool rigidAt(const Eigen::Vector3d& x, int segment) const;
  void placeMarkers();

  HandGeometry hand_;
  SkinOptions options_;
  TriangleMesh reference_;
  std::vector<Eigen::Vector3f> reference_normals_;
  std::vector<int> vertex_segment_;
  std::vector<Influence> influence_;
  std::vector<JointTerm> joint_terms_;
  std::vector<SimMarker> markers_;
  std::vector<std::vector<int>> segment_markers_;
};

std::vector<Eigen::Vector3f> vertexNormals(const TriangleMesh& mesh);

}  // namespace handscan::sim
