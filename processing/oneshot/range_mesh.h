// Range images to triangle meshes: one per scanner camera, in world coordinates, and their
// fusion for a frame set.
//
// A camera's mesh is a grid over its range image (every `step` pixels): each grid square with
// decoded corners gives two triangles, unless an edge is longer than the grid could be at that
// depth on a surface steeper than max_slope_deg; that is a depth discontinuity (an occlusion
// edge, a finger in front of the palm), and the mesh is split there rather than bridging it.
// Triangles face their camera, which the analysis needs for its pinhole pyramids.
//
// The fused mesh is the union of the cameras' meshes without duplicate sheets: where a camera
// earlier in the rig decoded the same surface (its depth agrees within `agree_mm`) and does not
// see it at a grazing angle, its triangles cover it and the later camera's are left out. One
// fixed order can never leave a point to two cameras that each defer to the other. Surface that
// only one camera decoded, or on which the cameras disagree, is kept from each.
#pragma once

#include <string>
#include <vector>

#include "core/calibration.h"
#include "core/mesh.h"
#include "processing/oneshot/decode.h"

namespace handscan {

struct RangeMeshOptions {
  int step = 4;               // pixels between grid vertices
  double max_slope_deg = 80;  // steeper than this between neighbours: a discontinuity
  double agree_mm = 1.0;      // fusion: depths that agree within this see the same surface
};

struct CameraMesh {
  int camera = -1;  // index in the rig
  TriangleMesh mesh;
  std::vector<float> confidence;        // per vertex, 0..1
  std::vector<Eigen::Vector3f> normal;  // per vertex, unit, towards the camera
};

// \context Pure functions; safe from any thread.
CameraMesh meshRangeImage(const RangeImage& range, const PinholeModel& camera, int camera_index,
                          const RangeMeshOptions& options = {});

struct FusedMesh {
  TriangleMesh mesh;
  std::vector<int32_t> camera;  // per vertex: the rig index of the camera it came from
};

// `ranges[k]` is the range image `meshes[k]` was made from; `cameras` the rig's cameras.
FusedMesh fuseMeshes(const std::vector<CameraMesh>& meshes,
                     const std::vector<const RangeImage*>& ranges,
                     const std::vector<CameraCalibration>& cameras,
                     const RangeMeshOptions& options = {});

}  // namespace handscan
