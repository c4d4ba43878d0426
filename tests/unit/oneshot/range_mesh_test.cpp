// Meshing range images and fusing the meshes of several cameras, on analytic spheres: the mesh
// splits at depth discontinuities instead of bridging them, faces its camera, and the fused mesh
// has one sheet where the views overlap (no duplicate sheets offset by more than the noise) and
// no holes that the cameras' own meshes did not have.
#include "processing/oneshot/range_mesh.h"

#include <gtest/gtest.h>

#include <random>

#include "tests/support/look_at.h"

namespace handscan {
namespace {

struct Sphere {
  Eigen::Vector3d c;
  double r;
};
// A big sphere and a small one in front of it (seen from +z): an occlusion edge.
const Sphere kBig{{0, 0, 0}, 30}, kSmall{{0, 0, 42}, 8};
constexpr double kNoise = 0.05;  // mm

CameraCalibration camera(const Eigen::Vector3d& centre) {
  CameraCalibration m;
  m.width = 640;
  m.height = 480;
  m.K << 1500, 0, 319.5, 0, 1500, 239.5, 0, 0, 1;
  m.dist << -0.05, 0, 0, 0, 0;
  testing::lookAtOrigin(centre, &m);
  m.role = CameraRole::kScanner;
  return m;
}

// Distance along the ray to the nearest sphere, or NaN.
double hit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Sphere& s) {
  const Eigen::Vector3d oc = o - s.c;
  const double b = oc.dot(d), c = oc.squaredNorm() - s.r * s.r, disc = b * b - c;
  return disc < 0 ? NAN : -b - std::sqrt(disc);
}
double hitScene(const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double a = hit(o, d, kBig), b = hit(o, d, kSmall);
  return std::isnan(a) ? b : std::isnan(b) ? a : std::min(a, b);
}
double surfaceDistance(const Eigen::Vector3d& p) {
  return std::min(std::abs((p - kBig.c).norm() - kBig.r),
                  std::abs((p - kSmall.c).norm() - kSmall.r));
}

RangeImage rangeOf(const CameraCalibration& cam, std::mt19937& rng) {
  std::normal_distribution<double> noise(0, kNoise);
  RangeImage r;
  r.depth = cv::Mat(cam.height, cam.width, CV_32F, cv::Scalar(NAN));
  r.confidence = cv::Mat::zeros(cam.height, cam.width, CV_8U);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const Eigen::Vector3d d = cam.pixelRay(x, y);
      const double t = hitScene(cam.center(), d);
      if (std::isnan(t)) continue;
      const double z = cam.toCamera(cam.center() + t * d).z();
      r.depth.at<float>(y, x) = static_cast<float>(z + noise(rng));
      r.confidence.at<uint8_t>(y, x) = 200;
    }
  return r;
}

// Möller–Trumbore: distance along the line o + s·d to the triangle, or NaN.
double crossTriangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                     const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a, p = d.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-12) return NAN;
  const Eigen::Vector3d s = o - a;
  const double u = s.dot(p) / det;
  if (u < 0 || u > 1) return NAN;
  const Eigen::Vector3d q = s.cross(e1);
  const double v = d.dot(q) / det;
  if (v < 0 || u + v > 1) return NAN;
  return e2.dot(q) / det;
}

class RangeMeshTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937 rng(3);
    for (const Eigen::Vector3d& dir : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.5, 0.1, 0.86),
                                       Eigen::Vector3d(-0.45, -0.1, 0.89)}) {
      cameras.push_back(camera(420 * dir.normalized()));
      ranges.push_back(rangeOf(cameras.back(), rng));
    }
    for (size_t k = 0; k < cameras.size(); ++k)
      meshes.push_back(meshRangeImage(ranges[k], cameras[k], static_cast<int>(k), options));
  }
  RangeMeshOptions options{.step = 2};
  std::vector<CameraCalibration> cameras;
  std::vector<RangeImage> ranges;
  std::vector<CameraMesh> meshes;
};

TEST_F(RangeMeshTest, CameraMeshSplitsAtDiscontinuitiesAndFacesItsCamera) {
  for (size_t k = 0; k < meshes.size(); ++k) {
    const TriangleMesh& m = meshes[k].mesh;
    ASSERT_GT(m.triangles.size(), 10000u);
    const Eigen::Vector3d C = cameras[k].center();
    int bridging = 0, away = 0;
    for (const auto& t : m.triangles) {
      const Eigen::Vector3d a = m.vertices[static_cast<size_t>(t[0])].cast<double>(),
                            b = m.vertices[static_cast<size_t>(t[1])].cast<double>(),
                            c = m.vertices[static_cast<size_t>(t[2])].cast<double>();
      // A triangle from the small sphere to the big one has its centre on neither.
      bridging += surfaceDistance((a + b + c) / 3) > 0.5;
      away += (b - a).cross(c - a).dot(C - a) <= 0;
    }
    EXPECT_EQ(bridging, 0) << "camera " << k;
    EXPECT_EQ(away, 0) << "camera " << k;
  }
}

TEST_F(RangeMeshTest, FusedMeshHasOneSheetWhereViewsOverlap) {
  std::vector<const RangeImage*> r;
  for (const auto& x : ranges)
    r.push_back(&x);
  const FusedMesh fused = fuseMeshes(meshes, r, cameras, options);
  ASSERT_EQ(fused.camera.size(), fused.mesh.vertices.size());
  // The plain union, for contrast: every overlap is doubled there.
  FusedMesh none;
  for (const auto& m : meshes) {
    const int base = static_cast<int>(none.mesh.vertices.size());
    none.mesh.vertices.insert(none.mesh.vertices.end(), m.mesh.vertices.begin(),
                              m.mesh.vertices.end());
    none.camera.insert(none.camera.end(), m.mesh.vertices.size(), m.camera);
    for (const auto& t : m.mesh.triangles)
      none.mesh.triangles.emplace_back(t[0] + base, t[1] + base, t[2] + base);
  }
  // Points of the big sphere that at least two cameras' meshes cover: the sheets a line along
  // the normal crosses there.
  std::mt19937 rng(9);
  std::normal_distribution<double> g;
  auto sheets = [&](const FusedMesh& m, const Eigen::Vector3d& p, const Eigen::Vector3d& n,
                    std::vector<double>* offsets) {
    std::vector<int> cams;
    for (const auto& t : m.mesh.triangles) {
      const double s =
          crossTriangle(p - 2 * n, n, m.mesh.vertices[static_cast<size_t>(t[0])].cast<double>(),
                        m.mesh.vertices[static_cast<size_t>(t[1])].cast<double>(),
                        m.mesh.vertices[static_cast<size_t>(t[2])].cast<double>());
      if (std::isnan(s) || s < 0 || s > 4) continue;
      const int cam = m.camera[static_cast<size_t>(t[0])];
      if (std::find(cams.begin(), cams.end(), cam) == cams.end()) cams.push_back(cam);
      if (offsets) offsets->push_back(s - 2);
    }
    return cams.size();
  };
  int overlap = 0, doubled_fused = 0, doubled_union = 0, holes = 0;
  std::vector<double> offsets;
  for (int i = 0; overlap < 150 && i < 5000; ++i) {
    Eigen::Vector3d n(g(rng), g(rng), std::abs(g(rng)) + 0.8);
    n.normalize();
    const Eigen::Vector3d p = kBig.c + kBig.r * n;
    const size_t in_union = sheets(none, p, n, nullptr);
    if (in_union < 2) continue;
    ++overlap;
    doubled_union += in_union >= 2;
    const size_t in_fused = sheets(fused, p, n, &offsets);
    holes += in_fused == 0;
    doubled_fused += in_fused >= 2;
  }
  ASSERT_EQ(overlap, 150);
  EXPECT_EQ(doubled_union, overlap);
  EXPECT_EQ(holes, 0);
  // Only along the seams, where the last triangles of one sheet overlap the next (a minority
  // of the overlap here, against all of it in the plain union), and within the noise.
  EXPECT_LT(doubled_fused, overlap / 5);
  for (double o : offsets)
    EXPECT_LT(std::abs(o), 6 * kNoise + 0.05);  // every sheet crossed lies on the sphere
}

}  // namespace
}  // namespace handscan
