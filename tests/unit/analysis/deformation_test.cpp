// The deformation stage's nearest observed triangle (Embree point query) against a brute force
// over every triangle, the paper's 15 mm rule, degenerate triangles and an empty observation;
// the signed value and the one-sided deformation made of it.
#include "processing/analysis/deformation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <utility>

#include "processing/analysis/analysis.h"

namespace handscan {
namespace {

// A noisy range-image-like sheet: an (n+1)² grid over [0, size]² with waves and noise in z, two
// triangles per cell, and the cells of a disc cut out (an inner boundary beside the outer one).
TriangleMesh noisySheet(int n, float size, uint32_t seed, bool hole) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> noise(-0.4f, 0.4f);
  TriangleMesh m;
  const float step = size / static_cast<float>(n);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const float x = static_cast<float>(i) * step, y = static_cast<float>(j) * step;
      m.vertices.emplace_back(x, y, 3.0f * std::sin(0.08f * x) * std::cos(0.05f * y) + noise(rng));
    }
  auto id = [n](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const float cx = (static_cast<float>(i) + 0.5f) * step - 0.6f * size;
      const float cy = (static_cast<float>(j) + 0.5f) * step - 0.4f * size;
      if (hole && cx * cx + cy * cy < 0.01f * size * size) continue;
      m.triangles.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      m.triangles.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  return m;
}

bool degenerate(const TriangleMesh& m, const Eigen::Vector3i& t) {
  const Eigen::Vector3d a = m.vertices[t[0]].cast<double>(), b = m.vertices[t[1]].cast<double>(),
                        c = m.vertices[t[2]].cast<double>();
  return (b - a).cross(c - a).squaredNorm() == 0;
}

// The brute force: every non-degenerate triangle, and the boundary from a map of edge uses.
struct BruteForce {
  const TriangleMesh& mesh;
  std::map<std::pair<int, int>, int> edge_uses;
  std::set<int> boundary_vertices;

  explicit BruteForce(const TriangleMesh& m) : mesh(m) {
    for (const auto& t : m.triangles) {
      if (degenerate(m, t)) continue;
      for (int e = 0; e < 3; ++e)
        ++edge_uses[std::minmax(t[e], t[(e + 1) % 3])];
    }
    for (const auto& [edge, uses] : edge_uses)
      if (uses == 1) boundary_vertices.insert({edge.first, edge.second});
  }

  bool onBoundary(const Eigen::Vector3i& t, TriangleFeature f) const {
    auto edge = [&](int a, int b) { return edge_uses.at(std::minmax(t[a], t[b])) == 1; };
    switch (f) {
      case TriangleFeature::kFace:
        return false;
      case TriangleFeature::kEdgeAB:
        return edge(0, 1);
      case TriangleFeature::kEdgeBC:
        return edge(1, 2);
      case TriangleFeature::kEdgeCA:
        return edge(2, 0);
      case TriangleFeature::kVertexA:
        return boundary_vertices.count(t[0]) > 0;
      case TriangleFeature::kVertexB:
        return boundary_vertices.count(t[1]) > 0;
      case TriangleFeature::kVertexC:
        return boundary_vertices.count(t[2]) > 0;
    }
    return false;
  }

  TrianglePoint on(const Eigen::Vector3f& p, int triangle) const {
    const auto& t = mesh.triangles[triangle];
    return closestPointOnTriangle(p.cast<double>(), mesh.vertices[t[0]].cast<double>(),
                                  mesh.vertices[t[1]].cast<double>(),
                                  mesh.vertices[t[2]].cast<double>());
  }

  // The nearest distance (infinite without triangles) and the feature codes of every triangle
  // within `tie` mm of it: where several triangles are as near, any of their answers is right.
  double nearest(const Eigen::Vector3f& p, double tie, std::set<uint8_t>* codes) const {
    std::vector<std::pair<double, uint8_t>> all;
    double best = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < mesh.triangles.size(); ++i) {
      if (degenerate(mesh, mesh.triangles[i])) continue;
      const TrianglePoint tp = on(p, static_cast<int>(i));
      all.emplace_back(tp.distance,
                       featureCode(tp.feature, onBoundary(mesh.triangles[i], tp.feature)));
      best = std::min(best, tp.distance);
    }
    for (const auto& [d, code] : all)
      if (d <= best + tie) codes->insert(code);
    return best;
  }
};

TEST(Deformation, NearestAgreesWithABruteForceOnANoisySheetWithAHole) {
  const TriangleMesh mesh = noisySheet(32, 100, 7, true);
  ASSERT_GT(mesh.triangles.size(), 1900u);
  const ObservedSurface surface(mesh);
  const BruteForce brute(mesh);
  size_t outer_and_hole_edges = 0;
  for (const auto& [edge, uses] : brute.edge_uses)
    outer_and_hole_edges += uses == 1;
  EXPECT_EQ(surface.boundaryEdges(), outer_and_hole_edges);

  std::mt19937 rng(11);
  std::uniform_real_distribution<float> xy(-15, 115), z(-18, 18);
  const float radius = 15;
  int values = 0, boundary = 0, faces = 0, edges = 0, vertices = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3f p(xy(rng), xy(rng), z(rng));
    std::set<uint8_t> codes;
    // The search compares in float (≈ 1e-6 mm): triangles as near as that are ties.
    const double want = brute.nearest(p, 1e-5, &codes);
    const NearestObserved got = surface.nearest(p, radius);
    ASSERT_EQ(got.found, want <= radius) << p.transpose() << ": brute force " << want << " mm";
    if (!got.found) continue;
    ++values;
    EXPECT_NEAR(got.distance, want, 1e-5) << p.transpose();
    const uint8_t code = featureCode(got.feature, got.boundary);
    EXPECT_TRUE(codes.count(code))
        << p.transpose() << ": code " << int(code) << " (" << toString(got.feature)
        << "), brute force " << int(*codes.begin());
    // The reported triangle and point are the answer's own.
    ASSERT_GE(got.triangle, 0);
    const TrianglePoint own = brute.on(p, got.triangle);
    EXPECT_NEAR(own.distance, got.distance, 1e-5);
    EXPECT_EQ(own.feature, got.feature);
    EXPECT_LT((own.point.cast<float>() - got.point).norm(), 1e-4);
    boundary += got.boundary;
    faces += got.feature == TriangleFeature::kFace;
    edges += isEdge(got.feature);
    vertices += isVertex(got.feature);
  }
  // The sample reaches every case: beyond the radius, faces, edges, vertices, the boundary.
  EXPECT_GT(values, 1000);
  EXPECT_LT(values, 2000);
  EXPECT_GT(faces, 100);
  EXPECT_GT(edges, 20);
  EXPECT_GT(vertices, 5);
  EXPECT_GT(boundary, 50);
}

// measureDeformation starts each search from the previous point's triangle: on points in scan
// order (as a shape's are) and in random order it answers as nearest() does.
TEST(Deformation, MeasureMatchesNearestInScanAndRandomOrder) {
  const TriangleMesh mesh = noisySheet(40, 120, 3, true);
  const ObservedSurface surface(mesh);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> xy(-20, 140), z(-20, 20);
  std::vector<Eigen::Vector3f> points;
  for (float y = -20; y < 140; y += 0.7f)
    for (float x = -20; x < 140; x += 0.7f)
      points.emplace_back(x, y, 4 * std::sin(0.1f * x) + 3 * std::cos(0.13f * y));
  const size_t scanned = points.size();
  for (int i = 0; i < 20000; ++i)
    points.emplace_back(xy(rng), xy(rng), z(rng));
  std::vector<float> distance(points.size());
  std::vector<uint8_t> feature(points.size());
  measureDeformation(surface, points, 15, distance.data(), feature.data());
  const BruteForce brute(mesh);
  size_t values = 0, ties = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const NearestObserved n = surface.nearest(points[i], 15);
    if (!n.found) {
      EXPECT_TRUE(std::isnan(distance[i])) << points[i].transpose();
      EXPECT_EQ(feature[i], kNoValue);
      continue;
    }
    ++values;
    EXPECT_NEAR(distance[i], n.distance, 1e-5) << points[i].transpose();
    // Where the nearest point lies on an edge shared by two triangles, one may call it its face
    // (the foot on its rim) and the other its edge: both are right.
    if (feature[i] != featureCode(n.feature, n.boundary)) {
      std::set<uint8_t> codes;
      brute.nearest(points[i], 1e-5, &codes);
      EXPECT_TRUE(codes.count(feature[i]) && codes.size() > 1) << points[i].transpose();
      ++ties;
    }
  }
  EXPECT_GT(values, scanned);
  EXPECT_LT(ties, 20u);
}

// The signed value is the nearest observed point's offset along the point's normal: on a flat
// sheet at z = 0, a point at z = h with its normal +z (or tilted by 30°) gets −h, one whose
// normal is −z gets +h; its size is the distance. Without normals there is none.
TEST(Deformation, SignedValueIsTheOffsetAlongThePointsNormal) {
  TriangleMesh plane = noisySheet(20, 200, 1, false);
  for (auto& v : plane.vertices)
    v.z() = 0;
  const ObservedSurface surface(plane);
  std::vector<Eigen::Vector3f> points, normals;
  const Eigen::Vector3f tilted(std::sin(0.5236f), 0, std::cos(0.5236f));
  for (float h : {-3.0f, -0.4f, 0.7f, 2.5f})
    for (const Eigen::Vector3f& n : {Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(0, 0, -1), tilted})
      points.emplace_back(100, 100, h), normals.push_back(n);
  points.emplace_back(100, 100, 16), normals.emplace_back(0, 0, 1);  // beyond 15 mm
  const std::vector<Eigen::Vector3f> viewpoints(plane.triangles.size(), {100, 100, 500});
  std::vector<float> distance(points.size()), along(points.size());
  std::vector<uint8_t> feature(points.size());
  measureDeformation(surface, points, &normals, &viewpoints, 15, distance.data(), feature.data(),
                     along.data());
  for (size_t i = 0; i + 1 < points.size(); ++i) {
    const float h = points[i].z();
    // The nearest point is the foot (100, 100, 0): its offset along n is −h n_z.
    EXPECT_NEAR(along[i], -h * normals[i].z(), 1e-5)
        << "h " << h << " n " << normals[i].transpose();
    EXPECT_NEAR(distance[i], std::abs(h), 1e-5);
  }
  EXPECT_TRUE(std::isnan(along.back()));
  EXPECT_TRUE(std::isnan(distance.back()));
  std::fill(along.begin(), along.end(), 0.f);
  measureDeformation(surface, points, nullptr, nullptr, 15, distance.data(), feature.data(),
                     along.data());
  EXPECT_TRUE(std::isnan(along[0])) << "no normals, no sign";
}

// The one-sided deformation: each counted signed value less the point's smallest counted one;
// values not counted (facing away, boundary-nearest, none) take no part and get none.
TEST(Deformation, OneSidedIsEachCountedSignedValueLessThePointsSmallest) {
  Analysis a;
  a.points = 3;
  a.seqs = {0, 1, 2, 3};
  // One segment of three points 5 mm apart: a smoothing of 1 mm reaches no neighbour.
  a.shapes.resize(1);
  a.shapes[0].points = {{0, 0, 0}, {5, 0, 0}, {0, 5, 0}};
  a.first_point = {0};
  const float nan = std::nanf("");
  a.signed_deformation = {0.5f, -0.2f, 1.3f, -4.0f,  // -4 faces away: not counted
                          nan,  2.0f,  2.5f, 1.0f,   //
                          0.1f, 0.1f,  0.1f, 0.1f};
  a.deformation.resize(a.signed_deformation.size());
  for (size_t i = 0; i < a.deformation.size(); ++i)
    a.deformation[i] = std::abs(a.signed_deformation[i]);
  a.feature.assign(a.deformation.size(), kFaceCode);
  a.feature[3] |= kOppositeBit;
  a.feature[4] = kNoValue;
  a.feature[11] |= kBoundaryBit;
  const std::vector<float> want = {0.7f, 0.0f, 1.5f, nan,  nan,  1.0f,
                                   1.5f, 0.0f, 0.0f, 0.0f, 0.0f, nan};
  for (double smoothing : {0.0, 1.0}) {
    const std::vector<float> one = oneSidedDeformation(a, smoothing);
    ASSERT_EQ(one.size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      if (std::isnan(want[i]))
        EXPECT_TRUE(std::isnan(one[i])) << i << " smoothing " << smoothing;
      else
        EXPECT_NEAR(one[i], want[i], 1e-6) << i << " smoothing " << smoothing;
    }
  }
  // Smoothed over 6 mm, points 0 and 1 average their counted values per pose: pose 0 point 0's
  // alone (0.5; point 1 has none), pose 1 (−0.2 + 2.0) / 2, pose 2 (1.3 + 2.5) / 2, pose 3
  // point 1's alone (1.0; point 0's faces away). Point 2 is moved out of reach.
  a.shapes[0].points[2] = {0, 100, 0};
  const std::vector<float> six = oneSidedDeformation(a, 6.0);
  const float m0 = 0.5f, m1 = 0.9f, m2 = 1.9f, m3 = 1.0f;
  EXPECT_NEAR(six[0], m0 - m0, 1e-6);
  EXPECT_NEAR(six[1], m1 - m0, 1e-6);
  EXPECT_NEAR(six[2], m2 - m0, 1e-6);
  EXPECT_TRUE(std::isnan(six[3])) << "point 0 is not counted in pose 3";
  EXPECT_TRUE(std::isnan(six[4])) << "point 1 has no value in pose 0";
  EXPECT_NEAR(six[5], m1 - m1, 1e-6);
  EXPECT_NEAR(six[6], m2 - m1, 1e-6);
  EXPECT_NEAR(six[7], m3 - m1, 1e-6);
  EXPECT_NEAR(six[8], 0, 1e-6);
  a.signed_deformation.clear();
  EXPECT_TRUE(oneSidedDeformation(a).empty()) << "an analysis written before the signed values";
}

// A flat 200 × 200 mm sheet at z = 0; points 14.9 mm above and below its middle get a value,
// 15.1 mm none.
TEST(Deformation, FifteenMillimetreRule) {
  TriangleMesh plane = noisySheet(20, 200, 1, false);
  for (auto& v : plane.vertices)
    v.z() = 0;
  const ObservedSurface surface(plane);
  std::vector<Eigen::Vector3f> points;
  for (float x = 60; x <= 140; x += 7.3f)
    for (float y = 60; y <= 140; y += 9.1f)
      for (float z : {14.9f, -14.9f, 15.1f, -15.1f})
        points.emplace_back(x, y, z);
  std::vector<float> distance(points.size());
  std::vector<uint8_t> feature(points.size());
  measureDeformation(surface, points, 15, distance.data(), feature.data());
  for (size_t i = 0; i < points.size(); ++i) {
    if (std::abs(points[i].z()) < 15) {
      EXPECT_NEAR(distance[i], 14.9, 1e-5) << points[i].transpose();
      EXPECT_NE(feature[i], kNoValue);
      EXPECT_EQ(feature[i] & kBoundaryBit, 0);
    } else {
      EXPECT_TRUE(std::isnan(distance[i])) << points[i].transpose() << ": " << distance[i];
      EXPECT_EQ(feature[i], kNoValue);
    }
  }
}

// Zero-area triangles (a repeated index, two vertices at one place, three on a line) are no
// observation: never nearest, no boundary of their own, and they hide no boundary edge.
TEST(Deformation, DegenerateTrianglesAreSkipped) {
  TriangleMesh mesh = noisySheet(10, 50, 2, false);
  for (auto& v : mesh.vertices)
    v.z() = 0;
  const int rim_a = 0, rim_b = 1;  // the sheet's first edge, on its boundary
  const int n = static_cast<int>(mesh.vertices.size());
  mesh.vertices.emplace_back(20, 20, 5);  // n: 5 mm above the sheet
  mesh.vertices.emplace_back(20, 20, 5);  // n + 1: the same place
  mesh.vertices.emplace_back(21, 20, 5);  // n + 2
  mesh.vertices.emplace_back(22, 20, 5);  // n + 3: on the line through n and n + 2
  mesh.triangles.emplace_back(n, n, n + 2);
  mesh.triangles.emplace_back(n, n + 1, n + 2);
  mesh.triangles.emplace_back(n, n + 2, n + 3);
  mesh.triangles.emplace_back(rim_a, rim_b, rim_b);  // would make the rim edge used twice
  const ObservedSurface surface(mesh);

  const NearestObserved above = surface.nearest({21, 20, 6}, 15);
  ASSERT_TRUE(above.found);
  EXPECT_NEAR(above.distance, 6, 1e-5) << "the sheet, not the degenerate triangles 1 mm away";
  EXPECT_LT(above.triangle, static_cast<int>(mesh.triangles.size()) - 4);

  // Just outside the first rim edge: its nearest point is on the boundary.
  const NearestObserved rim = surface.nearest({2.5f, -1, 0.5f}, 15);
  ASSERT_TRUE(rim.found);
  EXPECT_TRUE(isEdge(rim.feature)) << toString(rim.feature);
  EXPECT_TRUE(rim.boundary) << "a degenerate triangle on the rim edge does not close it";
  EXPECT_EQ(surface.boundaryEdges(), 40u);

  TriangleMesh only_degenerate;
  only_degenerate.vertices = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  only_degenerate.triangles = {{0, 1, 2}, {0, 0, 1}};
  const ObservedSurface none(only_degenerate);
  EXPECT_FALSE(none.nearest({1, 0, 0.5f}, 15).found);
}

TEST(Deformation, AnEmptyObservationGivesNoValue) {
  const ObservedSurface surface(TriangleMesh{});
  EXPECT_FALSE(surface.nearest({0, 0, 0}, 15).found);
  EXPECT_EQ(surface.boundaryEdges(), 0u);
  const std::vector<Eigen::Vector3f> points = {{0, 0, 0}, {1, 2, 3}};
  std::vector<float> distance(2, 0);
  std::vector<uint8_t> feature(2, 9);
  measureDeformation(surface, points, 15, distance.data(), feature.data());
  for (int i = 0; i < 2; ++i) {
    EXPECT_TRUE(std::isnan(distance[i]));
    EXPECT_EQ(feature[i], kNoValue);
  }
}

}  // namespace
}  // namespace handscan
