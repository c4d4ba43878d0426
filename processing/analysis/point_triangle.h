// The nearest point of a triangle to a point, and which feature of the triangle it lies on: the
// perpendicular foot when it falls inside (face), else the nearest point of an edge or a vertex
// (the paper's section 3.1). Ericson's Voronoi-region walk ("Real-Time Collision Detection",
// 5.1.5), in double precision.
#pragma once

#include <Eigen/Core>

namespace handscan {

enum class TriangleFeature { kFace, kEdgeAB, kEdgeBC, kEdgeCA, kVertexA, kVertexB, kVertexC };
const char* toString(TriangleFeature f);
inline bool isEdge(TriangleFeature f) {
  return f == TriangleFeature::kEdgeAB || f == TriangleFeature::kEdgeBC ||
         f == TriangleFeature::kEdgeCA;
}
inline bool isVertex(TriangleFeature f) {
  return f == TriangleFeature::kVertexA || f == TriangleFeature::kVertexB ||
         f == TriangleFeature::kVertexC;
}

struct TrianglePoint {
  Eigen::Vector3d point;  // nearest point of the triangle
  TriangleFeature feature = TriangleFeature::kFace;
  double distance = 0;  // mm
};

// \context Pure.
TrianglePoint closestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                     const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace handscan
