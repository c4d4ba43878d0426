#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "simulator/clip.h"
#include "simulator/renderer.h"
#include "simulator/rig_layout.h"

namespace handscan::sim {
namespace {

// A square of side 2·half centred at c, spanned by unit vectors a, b (two triangles).
TriangleMesh square(const Eigen::Vector3f& c, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                    float half) {
  TriangleMesh m;
  m.vertices = {c - half * a - half * b, c + half * a - half * b, c + half * a + half * b,
                c - half * a + half * b};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

void setPlainScene(SceneRenderer& r, const TriangleMesh& m) {
  const Eigen::Vector3f n =
      (m.vertices[1] - m.vertices[0]).cross(m.vertices[2] - m.vertices[0]).normalized();
  r.setScene(m, std::vector<Eigen::Vector3f>(m.vertices.size(), n), m.vertices, {});
}

// The simulated rig of `cameras` cameras at width × height.
RigCalibration rigOf(int cameras, int width, int height) {
  RigOptions ro;
  ro.cameras = cameras;
  ro.width = width;
  ro.height = height;
  return makeRig(ro);
}

// Depth maps against an analytic plane, with OpenCV's own undistortPoints for the rays.
TEST(SimRender, DepthOfATiltedPlaneMatchesTheAnalyticPlaneToAHundredthOfAMillimetre) {
  RigOptions ro;
  ro.cameras = 4;
  const RigCalibration rig = makeRig(ro);
  const CameraCalibration& cam = rig.cameras[1];
  // Plane through the volume centre, tilted 35° and 20°, facing the camera roughly.
  const Eigen::Vector3d n =
      (Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(0.35, Eigen::Vector3d::UnitY()) * (cam.center().normalized()))
          .normalized();
  const Eigen::Vector3d c(-10, 5, 3);
  const Eigen::Vector3d a = n.unitOrthogonal(), b = n.cross(a);
  SceneRenderer renderer;
  setPlainScene(renderer, square(c.cast<float>(), a.cast<float>(), b.cast<float>(), 2000.f));
  RenderOptions opt;
  opt.effects.noise = false;
  const RenderedView view = renderer.render(cam, opt, true);
  ASSERT_EQ(view.depth.rows, cam.height);

  cv::Mat K, D;
  cv::eigen2cv(cam.K, K);
  Eigen::Matrix<double, 1, 5> d = cam.dist.transpose();
  cv::eigen2cv(d, D);
  std::vector<cv::Point2d> px, norm;
  for (int y = 0; y < cam.height; y += 7)
    for (int x = 0; x < cam.width; x += 7)
      px.emplace_back(x, y);
  cv::undistortPoints(
      px, norm, K, D, cv::noArray(), cv::noArray(),
      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-15));
  double worst = 0;
  for (size_t i = 0; i < px.size(); ++i) {
    const float z = view.depth.at<float>(static_cast<int>(px[i].y), static_cast<int>(px[i].x));
    ASSERT_TRUE(std::isfinite(z)) << "the plane covers every pixel";
    const Eigen::Vector3d xc = z * Eigen::Vector3d(norm[i].x, norm[i].y, 1.0);
    const Eigen::Vector3d xw = cam.R.transpose() * (xc - cam.t);
    worst = std::max(worst, std::abs(n.dot(xw - c)));
  }
  EXPECT_LT(worst, 0.01) << "mm off the analytic plane";
}

TEST(SimRender, BayerMosaicIsRGGBOfTheColourImage) {
  const RigCalibration rig = rigOf(2, 320, 240);
  const auto& cam = rig.cameras[0];
  SceneRenderer renderer;
  const Eigen::Vector3d toward = (cam.center() - Eigen::Vector3d(-15, 0, 0)).normalized();
  const Eigen::Vector3d a = toward.unitOrthogonal();
  setPlainScene(renderer, square(Eigen::Vector3f(-15, 0, 0), a.cast<float>(),
                                 toward.cross(a).cast<float>(), 1000.f));
  const StripePattern pattern;
  renderer.setProjector(rig.projector, &pattern);
  RenderOptions opt;
  opt.effects.noise = false;
  opt.format = PixelFormat::kRGB8;
  const cv::Mat rgb = renderer.render(cam, opt, false).image;  // BGR order
  opt.format = PixelFormat::kBayerRG8;
  const cv::Mat bayer = renderer.render(cam, opt, false).image;
  int differ = 0;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const int ch = (y % 2 == 0) ? (x % 2 == 0 ? 2 : 1) : (x % 2 == 0 ? 1 : 0);
      differ += bayer.at<uint8_t>(y, x) != rgb.at<cv::Vec3b>(y, x)[ch];
    }
  EXPECT_EQ(differ, 0);
  // The demosaic the tools use gives back the colour image where it is smooth.
  const cv::Mat back = toBgr(bayer);
  cv::Mat diff;
  cv::absdiff(back, rgb, diff);
  EXPECT_LT(cv::mean(diff)[0] + cv::mean(diff)[1] + cv::mean(diff)[2], 3 * 6.0);
}

TEST(SimRender, AnOccluderCastsAProjectorShadow) {
  const RigCalibration rig = rigOf(39, 400, 300);
  // Floor plane below the volume, and a small square between it and the projector.
  const Eigen::Vector3d pc = rig.projector.center();
  const Eigen::Vector3d floor_c(-15, 0, -40), up = (pc - floor_c).normalized();
  const Eigen::Vector3d a = up.unitOrthogonal(), b = up.cross(a);
  TriangleMesh m = square(floor_c.cast<float>(), a.cast<float>(), b.cast<float>(), 600.f);
  const TriangleMesh occ =
      square((floor_c + 150 * up).cast<float>(), a.cast<float>(), b.cast<float>(), 20.f);
  for (const auto& t : occ.triangles)
    m.triangles.push_back(t + Eigen::Vector3i::Constant(4));
  m.vertices.insert(m.vertices.end(), occ.vertices.begin(), occ.vertices.end());
  SceneRenderer renderer;
  renderer.setScene(m, std::vector<Eigen::Vector3f>(8, up.cast<float>()), m.vertices, {});
  const StripePattern pattern;
  renderer.setProjector(rig.projector, &pattern);
  // The floor point straight below the occluder (seen along the projector ray) is in shadow;
  // a floor point 60 mm aside is lit.
  EXPECT_FALSE(renderer.visible(floor_c + 0.05 * up, pc));
  EXPECT_TRUE(renderer.visible(floor_c + 60 * a + 0.05 * up, pc));
  // Find a camera that sees both and check the rendered lit mask agrees.
  int checked = 0;
  for (const auto& cam : rig.cameras) {
    const auto p_shadow = cam.project(floor_c), p_lit = cam.project(floor_c + 60 * a);
    if (!p_shadow || !p_lit) continue;
    auto inside = [&](const Eigen::Vector2d& p) {
      return p.x() > 2 && p.y() > 2 && p.x() < cam.width - 3 && p.y() < cam.height - 3;
    };
    if (!inside(*p_shadow) || !inside(*p_lit)) continue;
    if (!renderer.visible(cam.center(), floor_c + 0.05 * up) ||
        !renderer.visible(cam.center(), floor_c + 60 * a + 0.05 * up))
      continue;
    RenderOptions opt;
    const RenderedView v = renderer.render(cam, opt, true);
    EXPECT_EQ(v.lit.at<uint8_t>(static_cast<int>(std::lround(p_shadow->y())),
                                static_cast<int>(std::lround(p_shadow->x()))),
              0)
        << cam.name;
    EXPECT_EQ(v.lit.at<uint8_t>(static_cast<int>(std::lround(p_lit->y())),
                                static_cast<int>(std::lround(p_lit->x()))),
              255)
        << cam.name;
    if (++checked == 3) break;
  }
  EXPECT_GT(checked, 0);
}

}  // namespace
}  // namespace handscan::sim
