// The nearest point of a triangle, in every feature region, against a brute force over a fine
// sampling of the triangle.
#include "processing/analysis/point_triangle.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

namespace handscan {
namespace {

// Nearest sample of the triangle on a barycentric grid (n steps per side).
Eigen::Vector3d bruteForce(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                           const Eigen::Vector3d& b, const Eigen::Vector3d& c, int n) {
  Eigen::Vector3d best = a;
  double d = (p - a).squaredNorm();
  for (int i = 0; i <= n; ++i)
    for (int j = 0; i + j <= n; ++j) {
      const double u = static_cast<double>(i) / n, v = static_cast<double>(j) / n;
      const Eigen::Vector3d q = a + u * (b - a) + v * (c - a);
      if ((p - q).squaredNorm() < d) {
        d = (p - q).squaredNorm();
        best = q;
      }
    }
  return best;
}

TEST(PointTriangle, EveryFeatureRegionAgreesWithABruteForce) {
  const Eigen::Vector3d a(0, 0, 0), b(10, 0, 0), c(2, 8, 0);
  struct Case {
    Eigen::Vector3d p;
    TriangleFeature want;
  };
  const Case cases[] = {
      {{4, 3, 5}, TriangleFeature::kFace},      {{4, 3, -2}, TriangleFeature::kFace},
      {{5, -4, 1}, TriangleFeature::kEdgeAB},   {{8, 6, 2}, TriangleFeature::kEdgeBC},
      {{-3, 4, -1}, TriangleFeature::kEdgeCA},  {{-2, -2, 3}, TriangleFeature::kVertexA},
      {{14, -1, 1}, TriangleFeature::kVertexB}, {{2, 12, -2}, TriangleFeature::kVertexC},
  };
  for (const auto& k : cases) {
    const TrianglePoint t = closestPointOnTriangle(k.p, a, b, c);
    EXPECT_EQ(t.feature, k.want) << k.p.transpose() << ": " << toString(t.feature);
    const Eigen::Vector3d q = bruteForce(k.p, a, b, c, 400);
    EXPECT_NEAR(t.distance, (k.p - q).norm(), 0.02) << k.p.transpose();  // grid step 0.025 mm
    EXPECT_LE(t.distance, (k.p - q).norm() + 1e-9) << "never farther than a sample";
  }
}

TEST(PointTriangle, RandomPointsAndTrianglesNeverLoseToABruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-10, 10);
  auto v = [&] { return Eigen::Vector3d(u(rng), u(rng), u(rng)); };
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d a = v(), b = v(), c = v(), p = v();
    const TrianglePoint t = closestPointOnTriangle(p, a, b, c);
    const Eigen::Vector3d q = bruteForce(p, a, b, c, 120);
    EXPECT_LE(t.distance, (p - q).norm() + 1e-9);
    EXPECT_GT(t.distance, (p - q).norm() - 0.35);  // the grid's spacing on a 20 mm triangle
    if (t.feature == TriangleFeature::kFace) {
      // The perpendicular foot: p - point is normal to the plane.
      const Eigen::Vector3d n = (b - a).cross(c - a).normalized();
      EXPECT_NEAR(std::abs((p - t.point).normalized().dot(n)), 1, 1e-6);
    }
  }
}

}  // namespace
}  // namespace handscan
