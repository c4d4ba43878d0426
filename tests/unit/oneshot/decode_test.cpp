// One-shot decoding (in progress): the triangulation of a camera pixel with a projector column
// against an analytic plane, through both devices' lens distortion.
#include "processing/oneshot/decode.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

namespace handscan {
namespace {

PinholeModel device(const Eigen::Vector3d& centre, double f, int w, int h, double k1) {
  PinholeModel m;
  m.width = w;
  m.height = h;
  m.K << f, 0, w / 2.0 - 0.5, 0, f, h / 2.0 - 0.5, 0, 0, 1;
  m.dist << k1, 0.02, 0, 0, 0;
  const Eigen::Vector3d z = -centre.normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
  m.R.row(0) = x;
  m.R.row(1) = z.cross(x);
  m.R.row(2) = z;
  m.t = -m.R * centre;
  return m;
}

TEST(IntersectColumn, PixelAndProjectorColumnGiveThePointOnAnAnalyticPlane) {
  const PinholeModel camera = device({150, 20, 500}, 3000, 1600, 1200, -0.08);
  const PinholeModel projector = device({-120, 0, 520}, 2000, 1280, 800, 0.05);
  // A plane tilted 30°, 40 mm in front of the origin; points on it that both devices see.
  const Eigen::Vector3d n =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()) * Eigen::Vector3d::UnitZ();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-40, 40);
  for (int i = 0; i < 200; ++i) {
    Eigen::Vector3d p(u(rng), u(rng), 0);
    p -= n * (n.dot(p) - 40);  // onto the plane n·x = 40
    const auto pc = camera.project(p), pp = projector.project(p);
    ASSERT_TRUE(pc && pp);
    const auto x = intersectColumn(camera, pc->x(), pc->y(), projector, pp->x());
    ASSERT_TRUE(x.has_value());
    EXPECT_LT((*x - p).norm(), 1e-6) << "point " << i;
    EXPECT_NEAR(n.dot(*x), 40, 1e-6);
  }
  // A ray that runs parallel to the light plane meets nothing.
  EXPECT_FALSE(intersectColumn(camera, -1e7, 600, projector, 640).has_value());
}

}  // namespace
}  // namespace handscan
