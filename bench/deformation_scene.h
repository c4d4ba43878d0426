// A synthetic input for the deformation stage (processing/analysis/deformation.h) at the paper's
// scale, for its benchmarks beside Open3D and CGAL: per pose, the surface observed in it and the
// shape points its rigid motions place.
//
// The observed surface is a hand: a palm slab (a superquadric, 84 × 26 × 96 mm) with four
// fingers and a thumb (capped tubes of 7–10 mm radius bent by the pose's flexion), triangulated
// at about 1.2 mm (≈ 60k triangles), each part's triangles inside another part removed (seams, a
// boundary as in a fused range scan), holes where the pose hid the skin, 0.1 mm range noise, the
// whole moved rigidly by the pose. The shape points lie on the same parts, displaced along the
// normal by a non-rigid deformation (bulges at the joints growing with flexion, ±5 mm at most):
// every one lies within 12 mm of an observed triangle. Beyond them, `far_fraction` of the points
// float 16.5–40 mm above the back of the hand, farther than the 15 mm rule from every triangle
// (the palm is convex), so that they must get no value. Deterministic in the pose index.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace handscan::bench {

struct DeformationSceneOptions {
  size_t points = 155106;     // shape points per pose (the paper's 155,106)
  double far_fraction = 0.1;  // of `points`, placed where nothing was observed
  double edge_mm = 1.16;      // triangle size of the observed surface (≈ 60k triangles)
  int holes = 15;             // per pose, 3–9 mm radius
};

struct DeformationPose {
  TriangleMesh observed;  // world mm
  std::vector<Eigen::Vector3f> points;
  // The first `near_points` lie within 12 mm of `observed`; the rest farther than 16 mm.
  size_t near_points = 0;
};

DeformationPose makeDeformationPose(int pose, const DeformationSceneOptions& options = {});

// The files a baseline reads for pose `index`: DIR/pose_NNNN_{vertices,triangles,points}.npy,
// float32 arrays of 3 columns (the triangles' vertex indices as exact floats).
void writeDeformationPose(const std::filesystem::path& dir, int index, const DeformationPose& pose);
std::filesystem::path deformationPoseFile(const std::filesystem::path& dir, int index,
                                          const std::string& what);

// What a researcher would write today, run on those files: tests/bench/open3d_closest_points.py
// (Open3D's RaycastingScene built per pose, compute_closest_points, the 15 mm rule in numpy).
struct Open3dBaseline {
  bool ran = false;
  std::string error;  // why it did not run (no python, no open3d, a failed run)
  std::string version;
  int poses = 0;
  int threads = 0;
  // Each pose's best of the script's runs, averaged over the poses: scene build + queries + the
  // radius rule; and the scene build alone (add_triangles and the BVH's commit).
  double ms_per_pose = 0;
  double build_ms = 0;
  // Against `ours_distance` of pose 0, when given: values one side only, and the largest
  // difference where both have one (mm).
  size_t value_mismatches = 0;
  double max_difference_mm = 0;
};
std::filesystem::path defaultOpen3dScript();
// Runs `python script --dir DIR --poses N --repeats R --radius MM`, after writing `ours_distance`
// (pose 0's, NaN for no value) to DIR when not empty. \context Blocks for the script's run
// (seconds).
Open3dBaseline runOpen3dBaseline(const std::filesystem::path& dir, int poses, int repeats,
                                 float radius_mm, const std::vector<float>& ours_distance,
                                 const std::string& python = "/usr/bin/python3",
                                 const std::filesystem::path& script = defaultOpen3dScript());

}  // namespace handscan::bench
