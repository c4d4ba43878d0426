#include "simulator/level_set_mesh.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <mutex>

namespace handscan::sim {

TriangleMesh meshLevelSet(const std::function<double(const Eigen::Vector3d&)>& sdf,
                          const Eigen::AlignedBox3d& box, double voxel) {
  static std::once_flag init;
  std::call_once(init, [] { openvdb::initialize(); });
  const Eigen::Vector3i lo = (box.min() / voxel).array().floor().cast<int>();
  const Eigen::Vector3i hi = (box.max() / voxel).array().ceil().cast<int>();
  const Eigen::Vector3i n = hi - lo + Eigen::Vector3i::Ones();
  const float band = static_cast<float>(3.0 * voxel);
  std::vector<float> dense(static_cast<size_t>(n.x()) * n.y() * n.z());
  tbb::parallel_for(0, n.z(), [&](int k) {
    for (int j = 0; j < n.y(); ++j)
      for (int i = 0; i < n.x(); ++i) {
        const Eigen::Vector3d p = (lo + Eigen::Vector3i(i, j, k)).cast<double>() * voxel;
        dense[(static_cast<size_t>(k) * n.y() + j) * n.x() + i] = static_cast<float>(sdf(p));
      }
  });
  auto grid = openvdb::FloatGrid::create(band);
  grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  auto acc = grid->getAccessor();
  for (int k = 0; k < n.z(); ++k)
    for (int j = 0; j < n.y(); ++j)
      for (int i = 0; i < n.x(); ++i) {
        const float d = dense[(static_cast<size_t>(k) * n.y() + j) * n.x() + i];
        if (std::abs(d) < band) acc.setValue(openvdb::Coord(lo.x() + i, lo.y() + j, lo.z() + k), d);
      }
  // Voxels outside the band keep the background (+band): correct outside, so the box must
  // enclose the surface with a margin of at least one band.
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, tris, quads, 0.0, 0.0);

  TriangleMesh mesh;
  mesh.vertices.reserve(points.size());
  for (const auto& p : points)
    mesh.vertices.emplace_back(p.x(), p.y(), p.z());
  mesh.triangles.reserve(tris.size() + 2 * quads.size());
  for (const auto& t : tris)
    mesh.triangles.emplace_back(static_cast<int>(t[0]), static_cast<int>(t[1]),
                                static_cast<int>(t[2]));
  for (const auto& q : quads) {
    mesh.triangles.emplace_back(static_cast<int>(q[0]), static_cast<int>(q[1]),
                                static_cast<int>(q[2]));
    mesh.triangles.emplace_back(static_cast<int>(q[0]), static_cast<int>(q[2]),
                                static_cast<int>(q[3]));
  }
  // Orient outwards: the signed volume of a closed outward mesh is positive.
  double volume = 0;
  for (const auto& t : mesh.triangles)
    volume += mesh.vertices[t[0]].cast<double>().dot(
        mesh.vertices[t[1]].cast<double>().cross(mesh.vertices[t[2]].cast<double>()));
  if (volume < 0)
    for (auto& t : mesh.triangles)
      std::swap(t[1], t[2]);
  return mesh;
}

}  // namespace handscan::sim
