// Non-rigid deformation (the paper's section 3.1): how far each point of the segment shapes,
// placed by a pose's rigid motions, lies from the surface observed in that pose.
//
// Exactly as the paper: a shape point is kept when some observed triangle lies within `radius`
// (15 mm) of it — elsewhere the observation has a hole and the nearest triangle would belong to
// another part of the hand, so the point gets no value in that pose — and its deformation is the
// distance to the nearest observed triangle: the perpendicular foot when it falls inside the
// triangle, else the nearest point of its edges or vertices. Embree's rtcPointQuery finds the
// nearest triangle (a BVH over the observed mesh, queries in parallel with oneTBB): each search
// starts bounded by the previous point's triangle (a shape's points come in order), compares
// candidates in float relative to the point (≈ 1e-6 mm), and the answer — distance, point,
// feature, the 15 mm rule — is computed in double on the triangle found.
// tests/bench/analysis_bench.cpp times it beside Open3D and CGAL at the paper's scale.
//
// Each value records which feature of the triangle was nearest and whether that point lies on
// the observed mesh's boundary (an edge used by one triangle only, or a vertex on such an edge):
// the paper blames its outliers on badly formed triangles at mesh edges, so the statistics are
// reported with and without boundary-nearest values.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/mesh.h"
#include "processing/analysis/point_triangle.h"

namespace handscan {

// One value's feature code, as stored in deformation_feature.npy: 0 no value, 1 face, 2 edge,
// 3 vertex, plus kBoundaryBit when the nearest point lies on the observed mesh's boundary and
// kOppositeBit when the nearest observed triangle faces away (measureDeformation with normals).
enum FeatureCode : uint8_t {
  kNoValue = 0,
  kFaceCode = 1,
  kEdgeCode = 2,
  kVertexCode = 3,
  kBoundaryBit = 4,
  kOppositeBit = 8,  // the point faces away from the camera that observed its nearest triangle
};
uint8_t featureCode(TriangleFeature feature, bool boundary);

struct NearestObserved {
  bool found = false;  // a triangle within the radius
  float distance = 0;  // mm
  Eigen::Vector3f point = Eigen::Vector3f::Zero();
  int triangle = -1;
  TriangleFeature feature = TriangleFeature::kFace;
  bool boundary = false;
};

// The surface observed in one pose, with a BVH for nearest-triangle queries. \context Built on
// one thread; nearest() and measure() are safe from many threads at once. Holds a copy of the
// mesh. Degenerate triangles (zero area) are skipped.
class ObservedSurface {
 public:
  explicit ObservedSurface(TriangleMesh mesh);
  ~ObservedSurface();
  ObservedSurface(const ObservedSurface&) = delete;
  ObservedSurface& operator=(const ObservedSurface&) = delete;

  NearestObserved nearest(const Eigen::Vector3f& p, float radius) const;
  const TriangleMesh& mesh() const { return mesh_; }
  size_t boundaryEdges() const { return boundary_edges_; }

 private:
  friend struct ObservedSurfaceQuery;
  friend void measureDeformation(const ObservedSurface&, const std::vector<Eigen::Vector3f>&,
                                 const std::vector<Eigen::Vector3f>*,
                                 const std::vector<Eigen::Vector3f>*, float, float*, uint8_t*,
                                 float*);
  // nearest(), the search bounded by the triangle `*hint` (an Embree primitive, -1 for none),
  // which becomes the answer's.
  NearestObserved nearestFrom(const Eigen::Vector3f& p, float radius, int* hint) const;
  void findBoundary();
  void buildBvh();
  TriangleMesh mesh_;
  std::vector<uint8_t> boundary_;  // per triangle: bits 0-2 edges AB BC CA, bits 3-5 vertices A B C
  size_t boundary_edges_ = 0;
  struct Bvh;
  std::unique_ptr<Bvh> bvh_;
};

// Measures `points` (world mm) against `surface` in parallel: distance_mm[i] (NaN without a value)
// and feature[i] (a FeatureCode). Either output may be null. \context Uses oneTBB's arena.
// With `normals` (the points' outward normals) and `viewpoints` (per triangle of the surface's
// mesh, the centre of the camera that observed it; world), feature[i] also carries kOppositeBit
// when point i faces away from the camera that observed its nearest triangle: a point on a side
// that camera did not see, measured through the finger or palm to the observed side — within
// 15 mm on a thin finger, so the paper's rule alone gives it a value. With `normals`,
// signed_mm[i] (may be null) is the nearest observed point's offset along point i's normal:
// positive where the observed surface lies outside the shape, negative inside (NaN without a
// value).
void measureDeformation(const ObservedSurface& surface, const std::vector<Eigen::Vector3f>& points,
                        const std::vector<Eigen::Vector3f>* normals,
                        const std::vector<Eigen::Vector3f>* viewpoints, float radius_mm,
                        float* distance_mm, uint8_t* feature, float* signed_mm = nullptr);
inline void measureDeformation(const ObservedSurface& surface,
                               const std::vector<Eigen::Vector3f>& points, float radius_mm,
                               float* distance_mm, uint8_t* feature) {
  measureDeformation(surface, points, nullptr, nullptr, radius_mm, distance_mm, feature);
}

}  // namespace handscan
