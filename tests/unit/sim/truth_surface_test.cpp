// The truth-surface distance that `handscan process` counts wrong one-shot points by, against
// analytic planes (rays from OpenCV's own undistortPoints) and a brute-force triangle distance.
#include "drivers/sim/truth_surface.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

#include "drivers/sim/rig_layout.h"

namespace handscan::sim {
namespace {

// One camera of the default rig (1600×1200, lens distortion) and its pixels' rays from OpenCV.
struct View {
  CameraCalibration cam;
  cv::Mat rays;  // CV_64FC2, undistorted normalised (x/z, y/z)

  View() {
    RigOptions ro;
    ro.cameras = 2;
    cam = makeRig(ro).cameras[0];
    cv::Mat K, D;
    cv::eigen2cv(cam.K, K);
    const Eigen::Matrix<double, 1, 5> d = cam.dist.transpose();
    cv::eigen2cv(d, D);
    std::vector<cv::Point2d> px, norm;
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x)
        px.emplace_back(x, y);
    cv::undistortPoints(
        px, norm, K, D, cv::noArray(), cv::noArray(),
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
    rays.create(cam.height, cam.width, CV_64FC2);
    for (size_t i = 0; i < px.size(); ++i)
      rays.at<cv::Vec2d>(static_cast<int>(px[i].y), static_cast<int>(px[i].x)) = {norm[i].x,
                                                                                  norm[i].y};
  }
  Eigen::Vector3d ray(int x, int y) const {
    const auto& r = rays.at<cv::Vec2d>(y, x);
    return {r[0], r[1], 1};
  }
  // The depth map of the planes n·X = c (camera frame) the function picks per pixel.
  template <class Plane>
  FloatImage depth(Plane plane) const {
    FloatImage out{cam.height, cam.width, {}};
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const auto [n, c] = plane(x, y);
        out.data.push_back(static_cast<float>(c / n.dot(ray(x, y))));
      }
    return out;
  }
};

// A plane through a point 450 mm in front of the camera whose normal is `grazing_deg` from
// the optical axis.
std::pair<Eigen::Vector3d, double> plane(double grazing_deg) {
  const Eigen::Vector3d n =
      Eigen::AngleAxisd(grazing_deg * M_PI / 180, Eigen::Vector3d(0.3, 1, 0).normalized()) *
      Eigen::Vector3d(0, 0, -1);
  return {n, n.dot(Eigen::Vector3d(0, 0, 450))};
}

TEST(TruthSurface, DistanceOfPointsAlongTheRaysMatchesTheAnalyticPlaneAtAGrazingAngle) {
  const View view;
  const PixelRays rays(view.cam);
  for (double grazing : {20.0, 75.0}) {
    // A plane as (normal, offset); kept whole for the lambda (clang 14 cannot capture a
    // structured binding).
    const auto nc = plane(grazing);
    const auto& [n, c] = nc;
    const FloatImage depth = view.depth([&](int, int) { return nc; });
    const TruthSurface surface(rays, depth);
    std::mt19937 rng(3);
    std::uniform_int_distribution<int> ux(100, view.cam.width - 101),
        uy(100, view.cam.height - 101);
    // Depth errors that put about a third of the points beyond reach of the surface.
    const double reach_dz = 3 / std::cos(grazing * M_PI / 180);
    std::uniform_real_distribution<double> dz(-reach_dz, reach_dz);
    int near = 0, far = 0;
    for (int i = 0; i < 400; ++i) {
      const int x = ux(rng), y = uy(rng);
      const double z = depth.at(y, x) + dz(rng);
      const Eigen::Vector3d p = z * view.ray(x, y);
      const double truth = std::abs(n.dot(p) - c);
      const double incidence = std::acos(std::abs(n.dot(view.ray(x, y).normalized()))) * 180 / M_PI;
      const double d = surface.distance(p, 2.0);
      EXPECT_GE(d, truth - 1e-3) << "never nearer than the surface is (float depths)";
      if (truth < 1.9 && incidence < 80) {
        EXPECT_NEAR(d, truth, 0.01) << "grazing " << grazing << " px " << x << "," << y;
        ++near;
      } else if (truth > 2.1) {
        EXPECT_GE(d, 2.0) << "grazing " << grazing << ": beyond reach reads as at least reach";
        ++far;
      }
    }
    EXPECT_GT(near, 50);
    EXPECT_GT(far, 50);
    if (grazing > 70) {
      // A point 4 mm behind the truth depth at its pixel is well within 2 mm of this surface.
      const int x = view.cam.width / 2, y = view.cam.height / 2;
      const Eigen::Vector3d p = (depth.at(y, x) + 4) * view.ray(x, y);
      EXPECT_NEAR(surface.distance(p, 2.0), std::abs(n.dot(p) - c), 0.01);
      EXPECT_LT(surface.distance(p, 2.0), 1.5);
    }
  }
}

TEST(TruthSurface, ADepthStepIsNotBridged) {
  const View view;
  const PixelRays rays(view.cam);
  const Eigen::Vector3d n(0, 0, -1);
  const int step = view.cam.width / 2;
  // Left of the step a plane at z = 440, right of it at z = 450.
  const FloatImage depth =
      view.depth([&](int x, int) { return std::pair(n, x < step ? -440.0 : -450.0); });
  const TruthSurface surface(rays, depth);
  const int y = view.cam.height / 2;
  const Eigen::Vector3d between = 445 * view.ray(step, y);
  EXPECT_GE(surface.distance(between, 2.0), 2.0) << "5 mm from either plane";
  const Eigen::Vector3d in_front = 449.5 * view.ray(step + 1, y);
  EXPECT_NEAR(surface.distance(in_front, 2.0), 0.5, 0.01);
}

TEST(TruthSurface, PointTriangleDistanceMatchesABruteForceSearch) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-10, 10);
  auto random = [&] { return Eigen::Vector3d(u(rng), u(rng), u(rng)); };
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d a = random(), b = random(), c = random(), p = random();
    double brute = INFINITY;
    constexpr int kSteps = 400;
    for (int s = 0; s <= kSteps; ++s)
      for (int t = 0; s + t <= kSteps; ++t) {
        const Eigen::Vector3d q = a + (b - a) * s / kSteps + (c - a) * t / kSteps;
        brute = std::min(brute, (q - p).norm());
      }
    const double d = pointTriangleDistance(p, a, b, c);
    EXPECT_LE(d, brute + 1e-9);
    EXPECT_NEAR(d, brute, 0.05);
  }
}

}  // namespace
}  // namespace handscan::sim
