#include "processing/analysis/deformation.h"

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace handscan {

namespace {

RTCDevice sharedDevice() {
  // One device for the process: creating one costs milliseconds and it is thread-safe.
  static RTCDevice device = [] {
    RTCDevice d = rtcNewDevice(nullptr);
    if (!d) throw std::runtime_error("embree: rtcNewDevice failed");
    return d;
  }();
  return device;
}

constexpr uint8_t kEdgeBits[3] = {1, 2, 4};      // AB, BC, CA
constexpr uint8_t kVertexBits[3] = {8, 16, 32};  // A, B, C

}  // namespace

uint8_t featureCode(TriangleFeature feature, bool boundary) {
  uint8_t code = isVertex(feature) ? kVertexCode : isEdge(feature) ? kEdgeCode : kFaceCode;
  return boundary ? code | kBoundaryBit : code;
}

// Per Embree primitive, what the point query's callback needs, in one cache line, without
// following the mesh's indices: corner A, edges AB and AC, the unit normal, and a bounding
// sphere (centroid, radius) — the plane and the sphere reject half the candidates cheaply.
struct alignas(64) PackedTriangle {
  Eigen::Vector3f a, ab, ac, normal, centroid;
  float reach;
};

struct ObservedSurface::Bvh {
  RTCScene scene = nullptr;
  std::vector<uint32_t> primitive_triangle;  // Embree primitive → mesh triangle
  std::vector<PackedTriangle> packed;        // per Embree primitive
  ~Bvh() {
    if (scene) rtcReleaseScene(scene);
  }
};

namespace {

// The squared distance from the origin to the triangle (a, a + ab, a + ac), in float: Ericson's
// Voronoi-region walk as closestPointOnTriangle, on coordinates relative to the query point, so
// that the rounding is relative to the distance (≈ 1e-6 mm at 15 mm), not to the coordinates.
inline float squaredDistanceFromOrigin(const Eigen::Vector3f& a, const Eigen::Vector3f& ab,
                                       const Eigen::Vector3f& ac) {
  const float d1 = -ab.dot(a), d2 = -ac.dot(a);
  if (d1 <= 0 && d2 <= 0) return a.squaredNorm();
  const Eigen::Vector3f b = a + ab;
  const float d3 = -ab.dot(b), d4 = -ac.dot(b);
  if (d3 >= 0 && d4 <= d3) return b.squaredNorm();
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (a + d1 / (d1 - d3) * ab).squaredNorm();
  const Eigen::Vector3f c = a + ac;
  const float d5 = -ab.dot(c), d6 = -ac.dot(c);
  if (d6 >= 0 && d5 <= d6) return c.squaredNorm();
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (a + d2 / (d2 - d6) * ac).squaredNorm();
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)).squaredNorm();
  const float denom = 1 / (va + vb + vc);
  return (a + ab * (vb * denom) + ac * (vc * denom)).squaredNorm();
}

}  // namespace

ObservedSurface::ObservedSurface(TriangleMesh mesh) : mesh_(std::move(mesh)), bvh_(new Bvh) {
  const auto& v = mesh_.vertices;
  const auto& t = mesh_.triangles;
  // Zero-area triangles are no observation: neither in the BVH nor in the boundary (one laid on
  // a boundary edge would otherwise make it look used twice). Tested in double, where the
  // differences of float coordinates are exact, as closestPointOnTriangle computes.
  std::vector<uint32_t>& prim = bvh_->primitive_triangle;
  std::vector<PackedTriangle>& packed = bvh_->packed;
  prim.reserve(t.size());
  packed.reserve(t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    const Eigen::Vector3f a = v[t[i][0]], b = v[t[i][1]], c = v[t[i][2]];
    const Eigen::Vector3d n =
        (b.cast<double>() - a.cast<double>()).cross(c.cast<double>() - a.cast<double>());
    if (!(n.squaredNorm() > 0)) continue;
    prim.push_back(static_cast<uint32_t>(i));
    const Eigen::Vector3f centroid = (a + b + c) / 3;
    const float reach =
        std::sqrt(std::max({(a - centroid).squaredNorm(), (b - centroid).squaredNorm(),
                            (c - centroid).squaredNorm()}));
    packed.push_back(
        {a, b - a, c - a, n.normalized().cast<float>(), centroid, reach * (1 + 1e-5f) + 1e-6f});
  }
  // The boundary on one thread while Embree builds on the others.
  tbb::parallel_invoke([this] { findBoundary(); }, [this] { buildBvh(); });
}

void ObservedSurface::findBoundary() {
  const auto& v = mesh_.vertices;
  const auto& t = mesh_.triangles;
  const std::vector<uint32_t>& prim = bvh_->primitive_triangle;
  // An edge used by one triangle only. The edges are bucketed by their lower vertex (a counting
  // sort), then each short bucket is searched for a twin.
  std::vector<uint32_t> start(v.size() + 1, 0);
  auto lower = [&](uint32_t i, int e) {
    return static_cast<uint32_t>(std::min(t[i][e], t[i][(e + 1) % 3]));
  };
  auto upper = [&](uint32_t i, int e) {
    return static_cast<uint32_t>(std::max(t[i][e], t[i][(e + 1) % 3]));
  };
  for (const uint32_t i : prim)
    for (int e = 0; e < 3; ++e)
      ++start[lower(i, e) + 1];
  for (size_t k = 1; k < start.size(); ++k)
    start[k] += start[k - 1];
  std::vector<uint32_t> fill(start.begin(), start.end() - 1);
  std::vector<uint32_t> edges(start.back());  // triangle*3 + edge, by lower vertex
  for (const uint32_t i : prim)
    for (int e = 0; e < 3; ++e)
      edges[fill[lower(i, e)]++] = i * 3 + static_cast<uint32_t>(e);
  boundary_.assign(t.size(), 0);
  std::vector<uint8_t> vertex_on_boundary(v.size(), 0);
  for (size_t k = 0; k + 1 < start.size(); ++k)
    for (uint32_t x = start[k]; x < start[k + 1]; ++x) {
      const uint32_t tri = edges[x] / 3, e = edges[x] % 3, hi = upper(tri, static_cast<int>(e));
      uint32_t uses = 0;
      for (uint32_t y = start[k]; y < start[k + 1]; ++y)
        uses += upper(edges[y] / 3, static_cast<int>(edges[y] % 3)) == hi;
      if (uses != 1) continue;
      boundary_[tri] |= kEdgeBits[e];
      vertex_on_boundary[t[tri][e]] = 1;
      vertex_on_boundary[t[tri][(e + 1) % 3]] = 1;
      ++boundary_edges_;
    }
  for (const uint32_t i : prim)
    for (int c = 0; c < 3; ++c)
      if (vertex_on_boundary[t[i][c]]) boundary_[i] |= kVertexBits[c];
}

void ObservedSurface::buildBvh() {
  const auto& v = mesh_.vertices;
  const auto& t = mesh_.triangles;
  const std::vector<uint32_t>& prim = bvh_->primitive_triangle;
  // The BVH over the non-degenerate triangles. Low build quality (Morton codes) for scene and
  // geometry: a fifth of the default's build time, and the queries start from a near hint.
  RTCDevice device = sharedDevice();
  bvh_->scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(bvh_->scene, RTC_BUILD_QUALITY_LOW);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_LOW);
  // Embree pads vertex buffers it allocates for its 16-byte loads.
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), v.size()));
  for (size_t i = 0; i < v.size(); ++i)
    for (int k = 0; k < 3; ++k)
      vb[3 * i + k] = v[i][k];
  auto* ib = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), prim.size()));
  for (size_t i = 0; i < prim.size(); ++i)
    for (int k = 0; k < 3; ++k)
      ib[3 * i + k] = static_cast<uint32_t>(t[prim[i]][k]);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(bvh_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(bvh_->scene);
  // Embree's error code is the calling thread's.
  if (rtcGetDeviceError(device) != RTC_ERROR_NONE)
    throw std::runtime_error("embree: building the observed surface's BVH failed (" +
                             std::to_string(t.size()) + " triangles)");
}

ObservedSurface::~ObservedSurface() = default;

// The search keeps the nearest primitive by its float distance; nearestFrom() then computes the
// answer in double on that triangle alone.
struct ObservedSurfaceQuery {
  const PackedTriangle* packed;
  Eigen::Vector3f p;
  int best = -1;  // Embree primitive
  float best_d2, best_d;

  // Whether `tri` is nearer than the best so far (then it becomes the best). An exact tie (two
  // triangles sharing the nearest edge or vertex) goes to the lower primitive, so that the answer
  // does not depend on the order of the search (the hint, the threads' chunks).
  bool improves(const PackedTriangle& tri, int primitive) {
    const Eigen::Vector3f a = tri.a - p;
    const float plane = a.dot(tri.normal);
    if (plane * plane > best_d2) return false;
    const float reach = best_d + tri.reach;
    if ((tri.centroid - p).squaredNorm() > reach * reach) return false;
    const float d2 = squaredDistanceFromOrigin(a, tri.ab, tri.ac);
    if (!(d2 < best_d2 || (d2 == best_d2 && best >= 0 && primitive < best))) return false;
    best_d2 = d2;
    best_d = std::sqrt(d2);
    best = primitive;
    return true;
  }

  static bool callback(RTCPointQueryFunctionArguments* args) {
    auto* q = static_cast<ObservedSurfaceQuery*>(args->userPtr);
    const int prim = static_cast<int>(args->primID);
    if (!q->improves(q->packed[prim], prim)) return false;
    args->query->radius = q->best_d;
    return true;
  }
};

NearestObserved ObservedSurface::nearest(const Eigen::Vector3f& p, float radius) const {
  int hint = -1;
  return nearestFrom(p, radius, &hint);
}

NearestObserved ObservedSurface::nearestFrom(const Eigen::Vector3f& p, float radius,
                                             int* hint) const {
  NearestObserved out;
  if (bvh_->primitive_triangle.empty()) return out;
  ObservedSurfaceQuery q{bvh_->packed.data(), p, -1, radius * radius, radius};
  // The previous point's nearest triangle, when within the radius, bounds the search: the
  // shape's points come in order, neighbours near neighbours.
  if (*hint >= 0) q.improves(bvh_->packed[*hint], *hint);
  RTCPointQuery query;
  query.x = p.x();
  query.y = p.y();
  query.z = p.z();
  // A triangle at the bound itself is a tie; a hair more keeps Embree's float culling from
  // dropping a nearer one by rounding.
  query.radius = q.best >= 0 ? q.best_d * (1 + 1e-6f) + 1e-6f : radius;
  query.time = 0;
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  rtcPointQuery(bvh_->scene, &query, &context, &ObservedSurfaceQuery::callback, &q);
  if (q.best < 0) return out;
  *hint = q.best;

  const uint32_t tri = bvh_->primitive_triangle[q.best];
  const auto& t = mesh_.triangles[tri];
  const auto& v = mesh_.vertices;
  const TrianglePoint tp = closestPointOnTriangle(p.cast<double>(), v[t[0]].cast<double>(),
                                                  v[t[1]].cast<double>(), v[t[2]].cast<double>());
  // The 15 mm rule, decided in double.
  if (tp.distance > radius) return out;
  out.found = true;
  out.distance = static_cast<float>(tp.distance);
  out.point = tp.point.cast<float>();
  out.triangle = static_cast<int>(tri);
  out.feature = tp.feature;
  const uint8_t bits = boundary_[tri];
  switch (tp.feature) {
    case TriangleFeature::kFace:
      out.boundary = false;
      break;
    case TriangleFeature::kEdgeAB:
      out.boundary = bits & kEdgeBits[0];
      break;
    case TriangleFeature::kEdgeBC:
      out.boundary = bits & kEdgeBits[1];
      break;
    case TriangleFeature::kEdgeCA:
      out.boundary = bits & kEdgeBits[2];
      break;
    case TriangleFeature::kVertexA:
      out.boundary = bits & kVertexBits[0];
      break;
    case TriangleFeature::kVertexB:
      out.boundary = bits & kVertexBits[1];
      break;
    case TriangleFeature::kVertexC:
      out.boundary = bits & kVertexBits[2];
      break;
  }
  return out;
}

void measureDeformation(const ObservedSurface& surface, const std::vector<Eigen::Vector3f>& points,
                        const std::vector<Eigen::Vector3f>* normals,
                        const std::vector<Eigen::Vector3f>* viewpoints, float radius_mm,
                        float* distance_mm, uint8_t* feature, float* signed_mm) {
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  tbb::parallel_for(
      tbb::blocked_range<size_t>(0, points.size(), 1024), [&](const tbb::blocked_range<size_t>& r) {
        int hint = -1;
        for (size_t i = r.begin(); i != r.end(); ++i) {
          const NearestObserved n = surface.nearestFrom(points[i], radius_mm, &hint);
          if (distance_mm) distance_mm[i] = n.found ? n.distance : kNaN;
          if (signed_mm)
            signed_mm[i] = n.found && normals ? (n.point - points[i]).dot((*normals)[i]) : kNaN;
          if (!feature) continue;
          uint8_t code = n.found ? featureCode(n.feature, n.boundary) : uint8_t(kNoValue);
          // A point facing away from the camera that saw its nearest triangle is on a side that
          // camera did not see: its value measures through the hand.
          if (n.found && normals && viewpoints &&
              (*normals)[i].dot((*viewpoints)[n.triangle] - points[i]) <= 0)
            code |= kOppositeBit;
          feature[i] = code;
        }
      });
}

}  // namespace handscan
