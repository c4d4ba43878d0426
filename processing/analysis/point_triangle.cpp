#include "processing/analysis/point_triangle.h"

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<TriangleFeature> kTriangleFeatureNames[] = {
    {TriangleFeature::kFace, "face"},        {TriangleFeature::kEdgeAB, "edge_ab"},
    {TriangleFeature::kEdgeBC, "edge_bc"},   {TriangleFeature::kEdgeCA, "edge_ca"},
    {TriangleFeature::kVertexA, "vertex_a"}, {TriangleFeature::kVertexB, "vertex_b"},
    {TriangleFeature::kVertexC, "vertex_c"}};

const char* toString(TriangleFeature f) {
  return nameIn(kTriangleFeatureNames, f);
}

TrianglePoint closestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                     const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  auto done = [&](const Eigen::Vector3d& q, TriangleFeature f) {
    return TrianglePoint{q, f, (p - q).norm()};
  };
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return done(a, TriangleFeature::kVertexA);
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return done(b, TriangleFeature::kVertexB);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return done(a + d1 / (d1 - d3) * ab, TriangleFeature::kEdgeAB);
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return done(c, TriangleFeature::kVertexC);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return done(a + d2 / (d2 - d6) * ac, TriangleFeature::kEdgeCA);
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return done(b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b), TriangleFeature::kEdgeBC);
  const double denom = 1.0 / (va + vb + vc);
  return done(a + ab * (vb * denom) + ac * (vc * denom), TriangleFeature::kFace);
}

}  // namespace handscan
