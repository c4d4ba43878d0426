// Triangle meshes and their PLY files (binary little-endian, with optional per-vertex scalars).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace handscan {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;   // mm
  std::vector<Eigen::Vector3i> triangles;  // counter-clockwise seen from outside
};

// A named per-vertex property written beside x, y, z.
struct VertexScalar {
  std::string name;
  std::vector<float> values;
};
struct VertexLabel {
  std::string name;
  std::vector<int32_t> values;
};

void writePly(const std::filesystem::path& path, const TriangleMesh& mesh,
              const std::vector<VertexScalar>& scalars = {},
              const std::vector<VertexLabel>& labels = {});

// Reads vertices and faces of a PLY file written by writePly (binary little-endian or ASCII,
// float x y z first; other vertex properties are skipped). Throws std::runtime_error naming the
// file and what is wrong.
TriangleMesh readPly(const std::filesystem::path& path);
// The same, also returning the named vertex properties (float, int or uchar, as float) of a
// binary PLY, one vector per name; a missing name is an error naming it.
TriangleMesh readPly(const std::filesystem::path& path, const std::vector<std::string>& names,
                     std::vector<std::vector<float>>* properties);

// Edges used by other than exactly two triangles (0 for a closed manifold mesh).
size_t countBoundaryOrNonManifoldEdges(const TriangleMesh& mesh);

}  // namespace handscan
