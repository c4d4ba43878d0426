// The one lens model (core/lens.h) against OpenCV's own projectPoints, in double and float, and
// its derivatives in Ceres' Jet against central differences.
#include "core/lens.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <vector>

namespace handscan {
namespace {

// A strong lens, every coefficient non-zero, so that a swapped or dropped term shows.
const double kCoefficients[5] = {-0.21, 0.083, 0.0017, -0.0011, -0.012};

std::vector<cv::Point3d> gridOfPoints() {
  std::vector<cv::Point3d> points;
  for (double x = -0.6; x <= 0.6; x += 0.1)
    for (double y = -0.45; y <= 0.45; y += 0.09)
      points.emplace_back(x, y, 1.0);  // normalised (x/z, y/z) with z = 1
  return points;
}

// projectPoints with K = I gives the distorted normalised coordinates themselves.
std::vector<cv::Point2d> openCvDistorted(const std::vector<cv::Point3d>& points) {
  std::vector<cv::Point2d> out;
  cv::projectPoints(points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Matx33d::eye(),
                    std::vector<double>(kCoefficients, kCoefficients + 5), out);
  return out;
}

TEST(Lens, DoubleMatchesOpenCvsProjectPoints) {
  const auto points = gridOfPoints();
  const auto expected = openCvDistorted(points);
  const auto lens = LensDistortion<double>::from(kCoefficients);
  for (size_t i = 0; i < points.size(); ++i) {
    double xd, yd;
    lens.apply(points[i].x, points[i].y, &xd, &yd);
    EXPECT_NEAR(xd, expected[i].x, 1e-12) << "at (" << points[i].x << ", " << points[i].y << ")";
    EXPECT_NEAR(yd, expected[i].y, 1e-12) << "at (" << points[i].x << ", " << points[i].y << ")";
  }
}

TEST(Lens, FloatAgreesWithOpenCvToFloatPrecision) {
  const auto points = gridOfPoints();
  const auto expected = openCvDistorted(points);
  const auto lens = LensDistortion<float>::from(kCoefficients);
  for (size_t i = 0; i < points.size(); ++i) {
    float xd, yd;
    lens.apply(static_cast<float>(points[i].x), static_cast<float>(points[i].y), &xd, &yd);
    // A float's precision at |x| < 1 is ~6e-8; a few operations give a few of them. At a
    // 1500 px focal length this is 1e-3 px.
    EXPECT_NEAR(xd, expected[i].x, 1e-6);
    EXPECT_NEAR(yd, expected[i].y, 1e-6);
  }
}

TEST(Lens, TangentialAndRadialComposeTheDistortion) {
  const auto lens = LensDistortion<double>::from(kCoefficients);
  const double x = 0.31, y = -0.27, r2 = x * x + y * y;
  double dx, dy, xd, yd;
  lens.tangential(x, y, r2, &dx, &dy);
  lens.apply(x, y, &xd, &yd);
  EXPECT_NEAR(xd, x * lens.radial(r2) + dx, 1e-15);
  EXPECT_NEAR(yd, y * lens.radial(r2) + dy, 1e-15);
}

TEST(Lens, JetDerivativesMatchCentralDifferences) {
  using Jet = ceres::Jet<double, 7>;  // x, y, k1, k2, p1, p2, k3
  const double x0 = 0.37, y0 = -0.22;
  const double at[7] = {x0,
                        y0,
                        kCoefficients[0],
                        kCoefficients[1],
                        kCoefficients[2],
                        kCoefficients[3],
                        kCoefficients[4]};
  Jet v[7];
  for (int i = 0; i < 7; ++i)
    v[i] = Jet(at[i], i);
  const LensDistortion<Jet> lens{v[2], v[3], v[4], v[5], v[6]};
  Jet xd, yd;
  lens.apply(v[0], v[1], &xd, &yd);

  const auto value = [](const double* p, int axis) {
    double ox, oy;
    LensDistortion<double>::from(p + 2).apply(p[0], p[1], &ox, &oy);
    return axis == 0 ? ox : oy;
  };
  for (int i = 0; i < 7; ++i) {
    double plus[7], minus[7];
    std::copy(at, at + 7, plus);
    std::copy(at, at + 7, minus);
    const double h = 1e-6;
    plus[i] += h;
    minus[i] -= h;
    EXPECT_NEAR(xd.v[i], (value(plus, 0) - value(minus, 0)) / (2 * h), 1e-8) << "d xd / d " << i;
    EXPECT_NEAR(yd.v[i], (value(plus, 1) - value(minus, 1)) / (2 * h), 1e-8) << "d yd / d " << i;
  }
  double ox, oy;
  LensDistortion<double>::from(kCoefficients).apply(x0, y0, &ox, &oy);
  EXPECT_EQ(xd.a, ox);  // the same expression, the same bits
  EXPECT_EQ(yd.a, oy);
}

}  // namespace
}  // namespace handscan
