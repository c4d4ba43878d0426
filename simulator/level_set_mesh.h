// Meshes the zero level set of a signed-distance function (OpenVDB volumeToMesh).
#pragma once

#include <Eigen/Geometry>
#include <functional>

#include "core/mesh.h"

namespace handscan::sim {

// Samples `sdf` (mm, negative inside) on a grid of `voxel` mm over `box`, in parallel, and
// returns a closed triangle mesh oriented outwards. `sdf` must be thread-safe.
TriangleMesh meshLevelSet(const std::function<double(const Eigen::Vector3d&)>& sdf,
                          const Eigen::AlignedBox3d& box, double voxel);

}  // namespace handscan::sim
