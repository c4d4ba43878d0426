#include "evaluation/truth_surface.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace handscan::sim {

PixelRays::PixelRays(const PinholeModel& camera)
    : camera_(camera), rays_(camera.height, camera.width, CV_32FC2) {
  for (int v = 0; v < camera.height; ++v)
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector2d n = camera.normalised(u, v);
      rays_.at<cv::Vec2f>(v, u) = {static_cast<float>(n.x()), static_cast<float>(n.y())};
    }
}

TruthSurface::TruthSurface(const PixelRays& rays, const FloatImage& depth,
                           TruthSurfaceOptions options)
    : rays_(rays), depth_(depth), options_(options) {}

Eigen::Vector3d TruthSurface::pointAt(int u, int v) const {
  const double z = depth_.at(v, u);
  const Eigen::Vector2d n = rays_.at(u, v);
  return {n.x() * z, n.y() * z, z};
}

double TruthSurface::distance(const Eigen::Vector3d& point, double reach_mm) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (!(point.z() > reach_mm)) return kInf;
  // A surface point within reach lies at depth >= z - reach and at most `reach` beside the ray,
  // so its pixel lies within this many pixels of the point's own (a margin for the distortion).
  const Eigen::Vector2d n(point.x() / point.z(), point.y() / point.z());
  const Eigen::Matrix3d& K = rays_.camera().K;
  const double f = std::max(K(0, 0), K(1, 1));
  const int r = static_cast<int>(std::ceil(f * reach_mm * (1 + std::abs(n.x()) + std::abs(n.y())) /
                                           (point.z() - reach_mm))) +
                2;
  const auto px_at = rays_.camera().projectCamera(point);
  if (!px_at) return kInf;
  const Eigen::Vector2d& px = *px_at;
  const int cu = static_cast<int>(std::lround(px.x())), cv = static_cast<int>(std::lround(px.y()));
  const int u0 = std::max(cu - r, 0), u1 = std::min(cu + r, depth_.cols - 1);
  const int v0 = std::max(cv - r, 0), v1 = std::min(cv + r, depth_.rows - 1);
  if (u0 > u1 || v0 > v1) return kInf;
  const int w = u1 - u0 + 1;
  thread_local std::vector<Eigen::Vector3d> pts;
  thread_local std::vector<char> ok;
  pts.assign(static_cast<size_t>(w) * static_cast<size_t>(v1 - v0 + 1), Eigen::Vector3d::Zero());
  ok.assign(pts.size(), 0);
  double best = kInf;
  for (int v = v0; v <= v1; ++v)
    for (int u = u0; u <= u1; ++u) {
      if (!std::isfinite(depth_.at(v, u))) continue;
      const size_t i =
          static_cast<size_t>(v - v0) * static_cast<size_t>(w) + static_cast<size_t>(u - u0);
      pts[i] = pointAt(u, v);
      ok[i] = 1;
      best = std::min(best, (pts[i] - point).norm());
    }
  const double e2 = options_.max_edge_mm * options_.max_edge_mm;
  const double min_cos = std::cos(options_.max_grazing_deg * M_PI / 180);
  auto surface = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
    if ((a - b).squaredNorm() > e2 || (b - c).squaredNorm() > e2 || (a - c).squaredNorm() > e2)
      return false;
    const Eigen::Vector3d normal = (b - a).cross(c - a);
    const Eigen::Vector3d sight = a + b + c;  // from the camera to the centroid, ×3
    return std::abs(normal.dot(sight)) >= min_cos * normal.norm() * sight.norm();
  };
  for (int v = v0; v < v1; ++v)
    for (int u = u0; u < u1; ++u) {
      const size_t i00 =
          static_cast<size_t>(v - v0) * static_cast<size_t>(w) + static_cast<size_t>(u - u0);
      const size_t i10 = i00 + 1, i01 = i00 + static_cast<size_t>(w), i11 = i01 + 1;
      // The quad's two triangles, each where its three corners are one surface.
      const size_t tri[2][3] = {{i00, i10, i11}, {i00, i11, i01}};
      for (const auto& t : tri) {
        if (!ok[t[0]] || !ok[t[1]] || !ok[t[2]]) continue;
        const Eigen::Vector3d &a = pts[t[0]], &b = pts[t[1]], &c = pts[t[2]];
        if (!surface(a, b, c)) continue;
        best = std::min(best, pointTriangleDistance(point, a, b, c));
      }
    }
  return best;
}

double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                             const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // The closest point by the Voronoi region of p: a vertex, an edge or the face.
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  const double denom = 1 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

}  // namespace handscan::sim
