#include "processing/oneshot/range_mesh.h"

#include <cmath>

namespace handscan {

CameraMesh meshRangeImage(const RangeImage& range, const PinholeModel& camera, int camera_index,
                          const RangeMeshOptions& o) {
  CameraMesh out;
  out.camera = camera_index;
  const int step = std::max(1, o.step);
  const int gw = (range.depth.cols - 1) / step + 1, gh = (range.depth.rows - 1) / step + 1;
  std::vector<int> index(static_cast<size_t>(gw * gh), -1);
  std::vector<float> depth(index.size(), NAN);
  const Eigen::Vector3d C = camera.center();
  for (int j = 0; j < gh; ++j)
    for (int i = 0; i < gw; ++i) {
      const int x = i * step, y = j * step;
      const float z = range.depth.at<float>(y, x);
      if (!std::isfinite(z)) continue;
      const Eigen::Vector3d ray = camera.pixelRay(x, y);
      const Eigen::Vector3d X = C + ray * (z / (camera.R * ray).z());
      index[static_cast<size_t>(j * gw + i)] = static_cast<int>(out.mesh.vertices.size());
      depth[static_cast<size_t>(j * gw + i)] = z;
      out.mesh.vertices.push_back(X.cast<float>());
      out.confidence.push_back(static_cast<float>(range.confidence.at<uint8_t>(y, x)) / 255.f);
    }
  // A grid edge at depth z spans step·z/f sideways; on a surface tilted by max_slope it can be
  // 1/cos(max_slope) times that long.
  const double f = camera.K(0, 0);
  const double stretch = 1 / std::cos(o.max_slope_deg * M_PI / 180);
  auto joined = [&](int a, int b) {
    const auto& A = out.mesh.vertices[static_cast<size_t>(a)];
    const auto& B = out.mesh.vertices[static_cast<size_t>(b)];
    const double z =
        std::min((camera.toCamera(A.cast<double>())).z(), (camera.toCamera(B.cast<double>())).z());
    return (A - B).norm() <= stretch * 1.5 * step * z / f;  // 1.5: the grid's diagonal
  };
  out.normal.assign(out.mesh.vertices.size(), Eigen::Vector3f::Zero());
  auto add = [&](int a, int b, int c) {
    if (a < 0 || b < 0 || c < 0) return;
    if (!joined(a, b) || !joined(b, c) || !joined(c, a)) return;
    const auto& A = out.mesh.vertices[static_cast<size_t>(a)];
    Eigen::Vector3f n = (out.mesh.vertices[static_cast<size_t>(b)] - A)
                            .cross(out.mesh.vertices[static_cast<size_t>(c)] - A);
    // Counter-clockwise seen from the camera, i.e. facing it.
    if (n.dot(C.cast<float>() - A) < 0) {
      std::swap(b, c);
      n = -n;
    }
    out.mesh.triangles.emplace_back(a, b, c);
    for (int v : {a, b, c})
      out.normal[static_cast<size_t>(v)] += n;
  };
  for (int j = 0; j + 1 < gh; ++j)
    for (int i = 0; i + 1 < gw; ++i) {
      const int a = index[static_cast<size_t>(j * gw + i)],
                b = index[static_cast<size_t>(j * gw + i + 1)],
                c = index[static_cast<size_t>((j + 1) * gw + i)],
                d = index[static_cast<size_t>((j + 1) * gw + i + 1)];
      add(a, b, c);
      add(b, d, c);
    }
  for (auto& n : out.normal)
    if (n.norm() > 0) n.normalize();
  return out;
}

FusedMesh fuseMeshes(const std::vector<CameraMesh>& meshes,
                     const std::vector<const RangeImage*>& ranges,
                     const std::vector<CameraCalibration>& cameras, const RangeMeshOptions& o) {
  TriangleMesh fused;
  std::vector<int32_t> from;
  for (size_t k = 0; k < meshes.size(); ++k) {
    const CameraMesh& m = meshes[k];
    // A vertex is covered by the cameras that see it more squarely and decoded the same
    // surface (a bit each); a triangle is left out when one camera covers all its corners.
    std::vector<uint64_t> covered(m.mesh.vertices.size(), 0);
    for (size_t v = 0; v < m.mesh.vertices.size(); ++v) {
      const Eigen::Vector3f& X = m.mesh.vertices[v];
      const Eigen::Vector3f& n = m.normal[v];
      if (n.squaredNorm() == 0) continue;
      for (size_t q = 0; q < meshes.size() && q < 64; ++q) {
        if (q == k) continue;
        const auto& other = cameras[static_cast<size_t>(meshes[q].camera)];
        const Eigen::Vector3f Cq = other.center().cast<float>();
        const float theirs = n.dot((Cq - X).normalized());
        // Cameras earlier in the rig cover later ones unless they see the point at a grazing
        // angle (beyond 70°). One fixed order, so that two cameras never leave a point to each
        // other, whatever the noise in their normals.
        if (q > k || theirs < 0.34f) continue;
        const auto p = other.project(X.cast<double>());
        if (!p) continue;
        // Covered when the four grid vertices around the projection are decoded and agree
        // with the point, so that camera q's mesh has its triangles there.
        const cv::Mat& d = ranges[q]->depth;
        const int step = std::max(1, o.step);
        const int i0 = static_cast<int>(std::floor(p->x() / step)) * step,
                  j0 = static_cast<int>(std::floor(p->y() / step)) * step;
        if (i0 < 0 || j0 < 0 || i0 + step >= d.cols || j0 + step >= d.rows) continue;
        const double z = other.toCamera(X.cast<double>()).z();
        bool agree = true;
        for (int jj : {j0, j0 + step})
          for (int ii : {i0, i0 + step}) {
            const float zq = d.at<float>(jj, ii);
            agree = agree && std::isfinite(zq) && std::abs(zq - z) < o.agree_mm;
          }
        if (agree) covered[v] |= uint64_t{1} << q;
      }
    }
    const int base = static_cast<int>(fused.vertices.size());
    fused.vertices.insert(fused.vertices.end(), m.mesh.vertices.begin(), m.mesh.vertices.end());
    from.insert(from.end(), m.mesh.vertices.size(), m.camera);
    for (const auto& t : m.mesh.triangles)
      if (!(covered[static_cast<size_t>(t[0])] & covered[static_cast<size_t>(t[1])] &
            covered[static_cast<size_t>(t[2])]))
        fused.triangles.emplace_back(t[0] + base, t[1] + base, t[2] + base);
  }
  // Drop the vertices no triangle uses.
  std::vector<int> remap(fused.vertices.size(), -1);
  FusedMesh out;
  for (auto& t : fused.triangles)
    for (int c = 0; c < 3; ++c) {
      int& r = remap[static_cast<size_t>(t[c])];
      if (r < 0) {
        r = static_cast<int>(out.mesh.vertices.size());
        out.mesh.vertices.push_back(fused.vertices[static_cast<size_t>(t[c])]);
        out.camera.push_back(from[static_cast<size_t>(t[c])]);
      }
      t[c] = r;
    }
  out.mesh.triangles = std::move(fused.triangles);
  return out;
}

}  // namespace handscan
