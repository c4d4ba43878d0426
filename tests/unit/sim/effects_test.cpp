// The physical effects (simulator/effects.h) against their physics on synthetic scenes: a
// defocused edge against the thin-lens formula, diffraction by wavelength, the sensor's noise
// against its model, the fixed pattern, crosstalk, the scattering's modulation transfer against
// its kernel, lateral chromatic aberration, vignetting, the thin prism, the projector's panel,
// response and blur, and the room's light. Each expectation is computed here from the textbook
// formula, not with the simulator's own functions.
#include "simulator/effects.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <numeric>
#include <opencv2/core.hpp>
#include <vector>

#include "simulator/clip.h"
#include "simulator/renderer.h"
#include "tests/support/temp_dir.h"

namespace handscan::sim {
namespace {

constexpr double kFocalPx = 2667;

PinholeModel camera(int width, int height) {
  PinholeModel c;
  c.width = width;
  c.height = height;
  c.K << kFocalPx, 0, (width - 1) / 2.0, 0, kFocalPx, (height - 1) / 2.0, 0, 0, 1;
  return c;
}

// A lens with defocus only: no diffraction, vignetting or chromatic aberration.
LensModel defocusOnly() {
  LensModel l;
  l.diffraction = false;
  l.vignetting = 0;
  l.lateral_ca_px = 0;
  return l;
}

// σ (px) of the blur across a vertical edge in channel c of row y: the second moment of the
// line spread function (the profile's derivative).
double edgeSigma(const cv::Mat& img, int y, int c, int x0, int x1) {
  std::vector<double> d;
  for (int x = x0; x < x1; ++x)
    d.push_back(img.at<cv::Vec3f>(y, x + 1)[c] - img.at<cv::Vec3f>(y, x)[c]);
  double w = 0, m1 = 0, m2 = 0;
  for (size_t i = 0; i < d.size(); ++i) {
    w += d[i];
    m1 += d[i] * static_cast<double>(i);
  }
  m1 /= w;
  for (size_t i = 0; i < d.size(); ++i)
    m2 += d[i] * (i - m1) * (i - m1);
  return std::sqrt(std::max(0.0, m2 / w));
}

cv::Mat stepImage(int width, int height, float lo, float hi) {
  cv::Mat img(height, width, CV_32FC3, cv::Scalar::all(lo));
  img(cv::Rect(width / 2, 0, width - width / 2, height)).setTo(cv::Scalar::all(hi));
  return img;
}

TEST(SimEffects, ADefocusedEdgeIsAsWideAsTheThinLensCircleOfConfusion) {
  const LensModel lens = defocusOnly();
  const int W = 160, H = 40;
  for (const double d : {520.0, 470.0, 430.0, 600.0, 680.0}) {
    const cv::Mat depth(H, W, CV_32F, cv::Scalar(d));
    const cv::Mat out = applyLens(stepImage(W, H, 0.2f, 0.8f), depth, camera(W, H), lens);
    // The thin lens: aperture A = f / N, the image of a point at d focused at s is a disk of
    // diameter A f |d − s| / (d (s − f)) on the sensor; a uniform disk's σ is its diameter / 4.
    const double f = lens.focal_mm, s = lens.focus_mm, A = f / lens.f_number;
    const double coc_px = A * f * std::abs(d - s) / (d * (s - f)) / lens.pixel_mm;
    const double expect = coc_px / 4;
    for (int c = 0; c < 3; ++c) {
      const double got = edgeSigma(out, H / 2, c, W / 2 - 30, W / 2 + 30);
      EXPECT_NEAR(got, expect, 0.03 + 0.03 * expect) << "depth " << d << " mm, channel " << c;
    }
    std::printf("depth %.0f mm: circle of confusion %.2f px, edge σ %.3f px (expected %.3f)\n", d,
                coc_px, edgeSigma(out, H / 2, 1, W / 2 - 30, W / 2 + 30), expect);
  }
}

TEST(SimEffects, DiffractionBlursRedMoreThanBlueByTheirWavelengths) {
  LensModel lens = defocusOnly();
  lens.diffraction = true;
  lens.f_number = 11;
  const int W = 160, H = 40;
  const cv::Mat depth(H, W, CV_32F, cv::Scalar(lens.focus_mm));
  const cv::Mat out = applyLens(stepImage(W, H, 0.1f, 0.9f), depth, camera(W, H), lens);
  // The Airy disk's Gaussian: σ = 0.42 λ N, here in pixels of 4.5 µm.
  const double blue = 0.42 * 0.46e-3 * 11 / 0.0045, red = 0.42 * 0.62e-3 * 11 / 0.0045;
  EXPECT_NEAR(edgeSigma(out, H / 2, 0, W / 2 - 30, W / 2 + 30), blue, 0.03);
  EXPECT_NEAR(edgeSigma(out, H / 2, 2, W / 2 - 30, W / 2 + 30), red, 0.03);
}

TEST(SimEffects, TheBlurOfADefocusedSurfaceReachesPastItsSilhouette) {
  const LensModel lens = defocusOnly();
  const int W = 160, H = 40;
  cv::Mat depth(H, W, CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  depth(cv::Rect(W / 2, 0, W - W / 2, H)).setTo(cv::Scalar(420.0));  // lit surface, defocused
  const cv::Mat out = applyLens(stepImage(W, H, 0.f, 1.f), depth, camera(W, H), lens);
  EXPECT_GT(out.at<cv::Vec3f>(H / 2, W / 2 - 1)[1], 0.05f)
      << "the background beside a defocused surface takes some of its light";
}

// Flat light `level` through a sensor without fixed pattern or crosstalk: mean and variance.
std::pair<double, double> flatStats(const SensorModel& s, float level, uint64_t seed) {
  const cv::Mat light(300, 300, CV_32FC3, cv::Scalar::all(level));
  const cv::Mat img = exposeElectrons(light, 1.0, s, false, seed);
  cv::Scalar mean, sd;
  cv::meanStdDev(img.reshape(1), mean, sd);
  return {mean[0], sd[0] * sd[0]};
}

TEST(SimEffects, SensorNoiseVarianceIsShotPlusReadPlusQuantisation) {
  SensorModel s;
  s.prnu = s.dsnu_e = s.hot_fraction = s.crosstalk = 0;
  for (const float level : {0.05f, 0.3f, 0.7f}) {
    const auto [mean, var] = flatStats(s, level, 7);
    // Electrons e = level · full well + dark; DN = e · 255 / full well; the variance in DN² is
    // g² (e + read²) for shot and read noise, plus 1/12 for rounding to whole DN.
    const double g = 255.0 / s.full_well_e, e = level * s.full_well_e + s.dark_e;
    const double expect = g * g * (e + s.read_noise_e * s.read_noise_e) + 1.0 / 12;
    EXPECT_NEAR(mean, g * e, 0.1) << level;
    EXPECT_NEAR(var, expect, 0.05 * expect) << level;
    std::printf("light %.2f: %.1f DN, variance %.3f DN² (model %.3f)\n", level, mean, var, expect);
  }
}

TEST(SimEffects, TheFixedPatternIsTheSameInEveryFrameAndAsLargeAsItsPrnu) {
  SensorModel s;
  s.dsnu_e = s.hot_fraction = s.crosstalk = 0;
  s.prnu = 0.03;
  const float level = 0.6f;
  const cv::Mat light(200, 200, CV_32FC3, cv::Scalar::all(level));
  cv::Mat sum(200, 200, CV_64FC3, cv::Scalar::all(0));
  constexpr int kFrames = 16;
  for (int i = 0; i < kFrames; ++i) {
    cv::Mat f;
    exposeElectrons(light, 1.0, s, false, 100 + i).convertTo(f, CV_64FC3);
    sum += f;
  }
  cv::Scalar mean, sd;
  const cv::Mat average = sum / kFrames;
  cv::meanStdDev(average.reshape(1), mean, sd);
  // The average of 16 frames keeps the fixed pattern (σ prnu · signal) and 1/16 of the
  // temporal variance.
  const double g = 255.0 / s.full_well_e, e = level * s.full_well_e + s.dark_e;
  const double temporal = g * g * (e + s.read_noise_e * s.read_noise_e) + 1.0 / 12;
  const double fixed = s.prnu * g * level * s.full_well_e;
  EXPECT_NEAR(sd[0] * sd[0], fixed * fixed + temporal / kFrames, 0.1 * fixed * fixed);
}

TEST(SimEffects, HotPixelsAreAsManyAsTheirFractionAndReadNearFullScaleInTheDark) {
  SensorModel s;
  s.hot_fraction = 1e-3;
  const cv::Mat dark(400, 400, CV_32FC3, cv::Scalar::all(0));
  const cv::Mat img = exposeElectrons(dark, 1.0, s, true, 3);
  const int hot = cv::countNonZero(img > 200);
  // Binomial(160000, 1e-3): 160 ± 12.6.
  EXPECT_NEAR(hot, 160, 4 * 12.6);
}

TEST(SimEffects, BayerCrosstalkLeaksIntoTheFourNeighbours) {
  SensorModel s;
  s.prnu = s.dsnu_e = s.dark_e = s.hot_fraction = s.read_noise_e = 0;
  s.crosstalk = 0.02;
  cv::Mat red(64, 64, CV_32FC3, cv::Scalar(0, 0, 0.8));  // BGR: red light only
  const cv::Mat img = exposeElectrons(red, 1.0, s, true, 5, false);
  // RGGB: (even, even) red; (odd x, even y) green with red left and right, blue above and
  // below; (odd, odd) blue with four greens around.
  const double r = img.at<uint8_t>(20, 20), g = img.at<uint8_t>(20, 21),
               b = img.at<uint8_t>(21, 21);
  EXPECT_NEAR(r, std::lround(0.8 * 255 * (1 - 4 * s.crosstalk)), 1);
  EXPECT_NEAR(g, std::lround(0.8 * 255 * 2 * s.crosstalk), 1);
  EXPECT_EQ(b, 0) << "no red pixel next to a blue one";
}

TEST(SimEffects, ScatteringLowersAStripesContrastAsItsKernelsTransferSays) {
  const SkinScatter k;
  const double px_per_mm = 5.1;  // the simulated rig's cameras at the volume centre
  for (const double period_px : {13.0, 26.0, 52.0}) {
    const int W = 520, H = 8;
    cv::Mat light(H, W, CV_32FC3);
    for (int x = 0; x < W; ++x)
      light.col(x).setTo(cv::Scalar::all(0.5 + 0.5 * std::cos(2 * M_PI * x / period_px)));
    const cv::Mat out = applySkinScatter(light, k, px_per_mm);
    const double f = 1 / (period_px / px_per_mm);  // cycles per mm
    for (int c = 0; c < 3; ++c) {
      // The modulation: the sinusoid's Fourier coefficient over 260 px (whole periods), away
      // from the borders, over the mean.
      double mean = 0, cosine = 0;
      const int x0 = 130, n = 260;
      for (int x = x0; x < x0 + n; ++x)
        mean += out.at<cv::Vec3f>(H / 2, x)[c] / n;
      for (int x = x0; x < x0 + n; ++x)
        cosine +=
            2.0 / n * (out.at<cv::Vec3f>(H / 2, x)[c] - mean) * std::cos(2 * M_PI * x / period_px);
      // A Gaussian of σ passes exp(−2π²σ²f²) of a sinusoid's modulation; the kernel is the
      // mixture of two.
      auto pass = [&](double sigma) { return std::exp(-2 * M_PI * M_PI * sigma * sigma * f * f); };
      const double expect =
          (1 - k.diffuse) * pass(k.surface_mm) + k.diffuse * pass(k.scatter_mm[c]);
      EXPECT_NEAR(cosine / mean, expect, 0.01) << period_px << " px, channel " << c;
    }
  }
  EXPECT_LT(scatterMtf(k, 2, 1 / (13 / px_per_mm)), scatterMtf(k, 0, 1 / (13 / px_per_mm)))
      << "red scatters further than blue";
}

TEST(SimEffects, LateralChromaticAberrationMovesRedOutAndBlueInByItsAmountAtTheCorner) {
  LensModel lens = defocusOnly();
  lens.focus_mm = 520;
  lens.lateral_ca_px = 1.0;
  const int W = 400, H = 300;
  const PinholeModel cam = camera(W, H);
  cv::Mat light(H, W, CV_32FC3, cv::Scalar::all(0));
  const int px = 340, py = 250;  // a small square near the corner
  light(cv::Rect(px - 2, py - 2, 5, 5)).setTo(cv::Scalar::all(1));
  const cv::Mat depth(H, W, CV_32F, cv::Scalar(520.0));
  const cv::Mat out = applyLens(light, depth, cam, lens);
  auto centroid = [&](int c) {
    double w = 0, sx = 0, sy = 0;
    for (int y = py - 10; y <= py + 10; ++y)
      for (int x = px - 10; x <= px + 10; ++x) {
        const double v = out.at<cv::Vec3f>(y, x)[c];
        w += v;
        sx += v * x;
        sy += v * y;
      }
    return Eigen::Vector2d(sx / w, sy / w);
  };
  const Eigen::Vector2d pp(cam.K(0, 2), cam.K(1, 2));
  const double corner = std::hypot(pp.x(), pp.y());
  const Eigen::Vector2d radial = (Eigen::Vector2d(px, py) - pp);
  const double shift = lens.lateral_ca_px * radial.norm() / corner;
  EXPECT_NEAR((centroid(2) - centroid(1)).dot(radial.normalized()), shift, 0.05) << "red out";
  EXPECT_NEAR((centroid(0) - centroid(1)).dot(radial.normalized()), -shift, 0.05) << "blue in";
}

TEST(SimEffects, VignettingFallsAsTheFourthPowerOfTheOffAxisCosine) {
  LensModel lens = defocusOnly();
  lens.vignetting = 1;
  const int W = 400, H = 300;
  const PinholeModel cam = camera(W, H);
  const cv::Mat light(H, W, CV_32FC3, cv::Scalar::all(0.5));
  const cv::Mat depth(H, W, CV_32F, cv::Scalar(lens.focus_mm));
  const cv::Mat out = applyLens(light, depth, cam, lens);
  for (const auto& [x, y] : {std::pair{0, 0}, std::pair{399, 299}, std::pair{200, 10}}) {
    const double theta = std::atan(std::hypot(x - cam.K(0, 2), y - cam.K(1, 2)) / kFocalPx);
    EXPECT_NEAR(out.at<cv::Vec3f>(y, x)[1], 0.5 * std::pow(std::cos(theta), 4), 1e-4);
  }
}

// A pattern of isolated stripes (8 px wide, 40 px apart) and a projector model without black
// level: each stripe's light is alone within ±16 px of its centre.
StripePatternSpec isolatedStripes() {
  StripePatternSpec spec;
  spec.width = 400;
  spec.window = 3;  // 10 stripes
  spec.period = 40;
  spec.duty = 0.2;
  return spec;
}

// Mean and variance (px²) of channel c's light about u0 (±half px), sampled every 1/16 px.
std::pair<double, double> lightMoments(const ProjectedPattern& p, double u0, double half,
                                       double sigma, int c) {
  double w = 0, m1 = 0, m2 = 0;
  for (double u = u0 - half; u <= u0 + half; u += 1.0 / 16) {
    const double v = p.rgb(u, sigma)[c];
    w += v;
    m1 += v * u;
    m2 += v * u * u;
  }
  m1 /= w;
  return {w / 16, m2 / w - m1 * m1};
}

TEST(SimEffects, TheProjectorsPanelShowsEachColumnInEightBitsThroughItsGammaAndBlackLevel) {
  const StripePattern pattern;
  ProjectorModel m;
  m.edge_sigma_px = 0.01;  // (almost) no lens: the panel itself
  m.fill = 1;
  const ProjectedPattern projected(pattern, m);
  double worst = 0;
  for (int u = 0; u < pattern.spec().width; ++u) {
    const auto code = pattern.rgb(u);
    const auto got = projected.rgbExact(u, 0.01);
    for (int c = 0; c < 3; ++c) {
      const double v = std::round(255.0 * code[c]) / 255.0;  // pattern.png's 8 bits
      worst = std::max(worst, std::abs(got[c] - (m.black + (1 - m.black) * std::pow(v, m.gamma))));
    }
  }
  EXPECT_LT(worst, 1e-4);
  // Between two mirrors the panel is dark (fill 0.92: 8 % of each pitch).
  m.fill = 0.92;
  const ProjectedPattern gaps(pattern, m);
  const int mid = static_cast<int>(std::lround(pattern.stripeCenter(20)));
  EXPECT_GT(gaps.rgbExact(mid, 0.01)[0] + gaps.rgbExact(mid, 0.01)[2], 0.5f);
  EXPECT_LT(gaps.rgbExact(mid + 0.5, 0.01)[0] + gaps.rgbExact(mid + 0.5, 0.01)[2], 1e-3f);
}

TEST(SimEffects, TheProjectorsBlurGrowsAwayFromItsFocusAsItsThinLensSays) {
  const ProjectorModel m;
  const ProjectedPattern p(StripePattern(isolatedStripes()), m);
  for (const double d : {460.0, 520.0, 560.0, 610.0, 680.0}) {
    const double f = m.focal_mm, s = m.focus_mm, A = f / m.f_number;
    const double coc = A * f * std::abs(d - s) / (d * (s - f)) / m.pixel_mm;
    const double expect = std::hypot(coc / 4, m.edge_sigma_px);
    EXPECT_NEAR(p.sigmaPx(d), expect, 1e-9) << d << " mm";
  }
  EXPECT_NEAR(p.sigmaPx(m.focus_mm), m.edge_sigma_px, 1e-12);
}

TEST(SimEffects, AProjectedStripeKeepsItsLightAndWidensByTheBlursVariance) {
  const StripePattern pattern(isolatedStripes());
  ProjectorModel m;
  m.black = 0;
  const ProjectedPattern p(pattern, m);
  const double u0 = pattern.stripeCenter(4);
  const int c = pattern.symbol(4) == 1 ? 2 : 0;  // its lit channel: red, or blue for symbol 1
  const auto [light0, var0] = lightMoments(p, u0, 16, m.edge_sigma_px, c);
  for (const double sigma : {0.6, 1.3, 2.5}) {
    const auto [light, var] = lightMoments(p, u0, 16, sigma, c);
    EXPECT_NEAR(light, light0, 0.005 * light0) << "σ " << sigma;
    const double expect = var0 + sigma * sigma - m.edge_sigma_px * m.edge_sigma_px;
    EXPECT_NEAR(var, expect, 0.02 * expect) << "σ " << sigma;
    // The precomputed profiles against the direct sum.
    for (double u = u0 - 10; u <= u0 + 10; u += 0.37)
      EXPECT_NEAR(p.rgb(u, sigma)[c], p.rgbExact(u, sigma)[c], 0.01) << "u " << u;
  }
}

// The green light of an RGB8 image (a marker's glow): its centroid (x, y) and its variance
// (px²) along x and y.
std::array<double, 4> greenMoments(const cv::Mat& img) {
  double w = 0, sx = 0, sy = 0, sxx = 0, syy = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const double g = img.at<cv::Vec3b>(y, x)[1];
      w += g;
      sx += g * x;
      sy += g * y;
      sxx += g * x * x;
      syy += g * y * y;
    }
  sx /= w;
  sy /= w;
  return {sx, sy, sxx / w - sx * sx, syy / w - sy * sy};
}

// A plane through `c` of unit normal n (a square of side 1000 mm) and a camera 400 mm away
// along n, looking at c.
struct PlaneView {
  TriangleMesh mesh;
  PinholeModel cam;
};
PlaneView planeFacing(const Eigen::Vector3d& n, int W, int H) {
  const Eigen::Vector3d c(0, 0, 0), a = n.unitOrthogonal(), b = n.cross(a);
  PlaneView v;
  v.mesh.vertices = {(c - 500 * a - 500 * b).cast<float>(), (c + 500 * a - 500 * b).cast<float>(),
                     (c + 500 * a + 500 * b).cast<float>(), (c - 500 * a + 500 * b).cast<float>()};
  v.mesh.triangles = {{0, 1, 2}, {0, 2, 3}};
  const Eigen::Vector3d center = c + 400 * n;
  const Eigen::Vector3d z = (c - center).normalized(), x = z.unitOrthogonal(), y = z.cross(x);
  v.cam = camera(W, H);
  v.cam.R.row(0) = x.transpose();
  v.cam.R.row(1) = y.transpose();
  v.cam.R.row(2) = z.transpose();
  v.cam.t = -v.cam.R * center;
  return v;
}

TEST(SimEffects, TheRoomsLightFallsAsTheSurfaceTurnsAwayFromTheCeiling) {
  RenderOptions o;
  o.effects = {.projector = false, .ambient = false, .albedo_variation = false, .noise = false};
  o.format = PixelFormat::kRGB8;
  o.room = RoomLight{.level = 0.5};
  // A surface of normal n gets (1 + n_z) / 2 of the light of one that faces the ceiling.
  auto mean = [&](const Eigen::Vector3d& n, const RenderOptions& opt) {
    const PlaneView v = planeFacing(n.normalized(), 64, 48);
    SceneRenderer r;
    r.setScene(v.mesh, std::vector<Eigen::Vector3f>(4, n.normalized().cast<float>()),
               v.mesh.vertices, {});
    return cv::mean(r.render(v.cam, opt, false).image);
  };
  const cv::Scalar up = mean(Eigen::Vector3d::UnitZ(), o);
  for (const double deg : {60.0, 90.0, 120.0}) {
    const double a = deg * M_PI / 180;
    const cv::Scalar tilted = mean(Eigen::Vector3d(std::sin(a), 0, std::cos(a)), o);
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(tilted[c] / up[c], (1 + std::cos(a)) / 2, 0.015) << deg << "°, channel " << c;
  }
  // Its colour is the room's: blue below green, as bgr says (on the skin's albedo).
  o.room->bgr = {1, 1, 1};
  const cv::Scalar white = mean(Eigen::Vector3d::UnitZ(), o);
  EXPECT_NEAR(up[0] / white[0], 0.9, 0.02);
  EXPECT_NEAR(up[2] / white[2], 0.95, 0.02);
  o.room.reset();
  EXPECT_EQ(mean(Eigen::Vector3d::UnitZ(), o)[1], 0) << "no light without the room's";
}

// The surface's reflection (SkinSurface): on a plane lit by a projector beside the camera, each
// pixel's specular light against the diffuse light beside it is Torrance–Sparrow's with
// Beckmann's facets over Lambert's, F D G / (4 cos i cos o) · π / albedo, written out here.
TEST(SimEffects, TheSkinsHighlightIsTorranceSparrowsWithBeckmannFacets) {
  const int W = 1200, H = 1200;
  PlaneView v = planeFacing(Eigen::Vector3d::UnitZ(), W, H);  // the camera at z = 400
  PinholeModel projector = camera(1280, 800);
  projector.K(0, 0) = projector.K(1, 1) = 2000;
  const Eigen::Vector3d pc(150, 0, 400);  // the mirror point at x = 75 mm, 500 px right
  const Eigen::Vector3d z = (-pc).normalized(), x = z.cross(Eigen::Vector3d::UnitY()).normalized(),
                        y = z.cross(x);
  projector.R.row(0) = x.transpose();
  projector.R.row(1) = y.transpose();
  projector.R.row(2) = z.transpose();
  projector.t = -projector.R * pc;
  const StripePattern pattern;
  SceneRenderer r;
  r.setScene(v.mesh, std::vector<Eigen::Vector3f>(4, Eigen::Vector3f::UnitZ()), v.mesh.vertices,
             {});
  r.setProjector(projector, &pattern);
  RenderOptions o;
  o.effects = {.ambient = false,
               .albedo_variation = false,
               .subsurface = false,
               .defocus = false,
               .noise = false};
  o.format = PixelFormat::kRGB8;
  o.exposure = 0.6;  // the highlight's peak below full scale
  const cv::Mat matte = r.render(v.cam, o, false).image;
  SkinSurface surface;
  surface.roughness = 0.1;  // a narrow lobe, so the image spans its fall-off
  o.skin_surface = surface;
  const cv::Mat glossy = r.render(v.cam, o, false).image;
  const double red_albedo = 0.78;  // the renderer's skin (docs/sim.md, "The renderer")
  const double f0 = std::pow((1.44 - 1) / (1.44 + 1), 2), m = surface.roughness;
  const Eigen::Vector3d cam_center = v.cam.center();
  int checked = 0;
  double peak = 0, peak_mm = 0, least = 1e9;
  for (double along = -80; along <= 80; along += 0.25) {  // the plane's line y = 0 through both
    const auto px = v.cam.project(Eigen::Vector3d(along, 0, 0));
    ASSERT_TRUE(px);
    const int u = static_cast<int>(std::lround(px->x())),
              row = static_cast<int>(std::lround(px->y()));
    ASSERT_TRUE(u >= 0 && u < W && row >= 0 && row < H) << along;
    const double lit = matte.at<cv::Vec3b>(row, u)[2];
    if (lit < 80) continue;  // on a bright red stripe
    const Eigen::Vector3d ray = v.cam.pixelRay(u, row);
    const Eigen::Vector3d p = cam_center + (-cam_center.z() / ray.z()) * ray;
    const Eigen::Vector3d l = (pc - p).normalized(), e = (cam_center - p).normalized();
    const Eigen::Vector3d n = Eigen::Vector3d::UnitZ(), h = (l + e).normalized();
    const double ci = n.dot(l), co = n.dot(e), ch = n.dot(h), eh = e.dot(h);
    const double D =
        std::exp(-(1 - ch * ch) / (ch * ch * m * m)) / (M_PI * m * m * std::pow(ch, 4));
    const double G = std::min({1.0, 2 * ch * co / eh, 2 * ch * ci / eh});
    const double F = f0 + (1 - f0) * std::pow(1 - eh, 5);
    const double expect = M_PI * F * D * G / (4 * ci * co) / red_albedo;
    const double got = (glossy.at<cv::Vec3b>(row, u)[2] - lit) / lit;
    EXPECT_NEAR(got, expect, 0.015 + 0.03 * expect) << along << " mm, pixel " << u << ", " << row;
    if (got > peak) peak = got, peak_mm = p.x();
    least = std::min(least, expect);
    ++checked;
  }
  EXPECT_GT(checked, 50);
  EXPECT_LT(least, 0.25 * peak) << "the lobe's fall-off, not only its peak";
  EXPECT_NEAR(peak_mm, 75, 3) << "the mirror direction";
  EXPECT_GT(peak, 0.5);
  std::printf("highlight: %d pixels as Torrance–Sparrow, peak %.2f of the diffuse at x = %.1f mm\n",
              checked, peak, peak_mm);
}

TEST(SimEffects, AThinPrismMovesAPointByItsCoefficientTimesTheRadiusSquared) {
  const int W = 1600, H = 1200;
  const PinholeModel cam = camera(W, H);
  // A large marker disk (15 mm: 80 px, so that its centroid is not the pixel grid's) seen
  // towards the corner, 500 mm away, facing the camera.
  const Eigen::Vector2d px(1450, 1050);
  const double nx = (px.x() - cam.K(0, 2)) / kFocalPx, ny = (px.y() - cam.K(1, 2)) / kFocalPx;
  const float radius = 15;
  const MarkerDisk disk{Eigen::Vector3f(500 * nx, 500 * ny, 500), -Eigen::Vector3f::UnitZ(),
                        radius};
  TriangleMesh far;  // the skin: one triangle far behind, out of view
  far.vertices = {{-1, -1, -5000}, {1, -1, -5000}, {0, 1, -5000}};
  far.triangles = {{0, 1, 2}};
  SceneRenderer r;
  r.setScene(far, std::vector<Eigen::Vector3f>(3, Eigen::Vector3f::UnitZ()), far.vertices, {disk});
  RenderOptions o;
  o.effects = {.projector = false, .ambient = false, .defocus = false, .noise = false};
  o.format = PixelFormat::kRGB8;
  auto centroid = [&](const RenderOptions& opt) {
    const auto m = greenMoments(r.render(cam, opt, false).image);
    return Eigen::Vector2d(m[0], m[1]);
  };
  const Eigen::Vector2d plain = centroid(o);
  LensModel lens = defocusOnly();
  lens.thin_prism = 1e-2;  // 20 times the preset's: a shift of 2.4 px to measure
  lens.thin_prism_angle = 0.7;
  o.lens = lens;
  const Eigen::Vector2d moved = centroid(o);
  // OpenCV's thin prism, s1 r² in x and s3 r² in y (normalised), here s1 = t cos θ, s3 = t sin θ,
  // with r of the point where it appears: that point x solves x = p + δ(x). Over the disk r²
  // averages r² of its centre + (its radius / 500 mm)² / 2.
  const Eigen::Vector2d dir(std::cos(lens.thin_prism_angle), std::sin(lens.thin_prism_angle));
  const Eigen::Vector2d p(nx, ny);
  Eigen::Vector2d x = p;
  for (int i = 0; i < 20; ++i)
    x = p + lens.thin_prism * (x.squaredNorm() + std::pow(radius / 500.0, 2) / 2) * dir;
  const double r2 = x.squaredNorm();
  const Eigen::Vector2d expect = kFocalPx * (x - p);
  const Eigen::Vector2d got = moved - plain;
  // Within 2 % (and 0.01 px, the centroid's own error): the disk's image is also stretched a
  // little more on its outer side.
  EXPECT_NEAR(got.x(), expect.x(), 0.01 + 0.02 * expect.norm()) << expect.transpose();
  EXPECT_NEAR(got.y(), expect.y(), 0.01 + 0.02 * expect.norm()) << expect.transpose();
  std::printf("thin prism at r² %.4f: moved (%.3f, %.3f) px, expected (%.3f, %.3f)\n", r2, got.x(),
              got.y(), expect.x(), expect.y());
}

TEST(SimEffects, TheHandsMotionSmearsAMarkerByItsTravelAndTheTriggerJitterShiftsIt) {
  const int W = 320, H = 240;
  const PinholeModel cam = camera(W, H);
  // A marker disk 500 mm away on a (black) skin plane just behind it, both moving 2 mm along
  // +x during the exposure: 10.7 px in the image.
  const MarkerDisk disk{Eigen::Vector3f(0, 0, 500), -Eigen::Vector3f::UnitZ(), 2.f};
  TriangleMesh plane;
  plane.vertices = {{-300, -300, 501}, {300, -300, 501}, {300, 300, 501}, {-300, 300, 501}};
  plane.triangles = {{0, 1, 2}, {0, 2, 3}};
  SceneRenderer r;
  r.setScene(plane, std::vector<Eigen::Vector3f>(4, -Eigen::Vector3f::UnitZ()), plane.vertices,
             {disk});
  const Eigen::Vector3f travel(2, 0, 0);
  r.setMotion(std::vector<Eigen::Vector3f>(4, travel), {travel});
  const double v = kFocalPx * 2 / 500;  // px
  RenderOptions o;
  o.effects = {.projector = false, .ambient = false, .defocus = false, .noise = false};
  o.format = PixelFormat::kRGB8;
  auto moments = [&](const RenderOptions& opt) {
    return greenMoments(r.render(cam, opt, false).image);
  };
  const auto still = moments(o);
  o.motion_blur = MotionBlur{};
  const auto moving = moments(o);
  // A box of the travel's length: its variance v²/12 adds along the motion (5 moments of the
  // exposure give 0.08 v², 4 % less), nothing across it; the centre stays (the exposure is
  // centred on the pose).
  EXPECT_NEAR(moving[2] - still[2], v * v / 12, 0.08 * v * v / 12);
  EXPECT_NEAR(moving[3], still[3], 0.05 * still[3]);
  EXPECT_NEAR(moving[0], still[0], 0.05);
  EXPECT_NEAR(moving[1], still[1], 0.05);
  // An exposure that starts a quarter late sees the marker a quarter of its travel further.
  o.exposure_offset = 0.25;
  const auto late = moments(o);
  EXPECT_NEAR(late[0] - still[0], 0.25 * v, 0.1);
  EXPECT_NEAR(late[1], still[1], 0.05);
  std::printf("motion of %.1f px: variance along it +%.2f px² (box %.2f), late by 1/4: %.2f px\n",
              v, moving[2] - still[2], v * v / 12, late[0] - still[0]);
  EXPECT_THROW(r.setMotion({travel}, {travel}), std::invalid_argument) << "one vertex of four";
}

TEST(SimEffects, PresetsAndEffectsAreNamedAndTheClipRecordsThem) {
  ClipOptions o;
  applyPreset(o, "realistic");
  EXPECT_TRUE(o.lens && o.skin_scatter && o.sensor && o.projection && o.room && o.motion_blur &&
              o.deformation && o.skin_surface);
  setEffect(o, "lens", false, "--disable");
  EXPECT_FALSE(o.lens);
  applyPreset(o, "ideal");
  EXPECT_FALSE(o.lens || o.skin_scatter || o.sensor || o.projection || o.room || o.motion_blur ||
               o.deformation || o.skin_surface);
  setEffect(o, "sensor", true, "--effects");
  EXPECT_TRUE(o.sensor);
  try {
    applyPreset(o, "blurry");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "--preset: expected ideal or realistic, got 'blurry'");
  }
  try {
    setEffect(o, "fog", true, "--effects");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--effects: unknown effect 'fog'"), std::string::npos);
  }
}

TEST(SimEffects, AClipRecordsItsPresetAndTheModelsValues) {
  const testing::TempDir dir("handscan_effects_clip");
  ClipOptions o;
  o.out = dir / "clip";
  o.poses = 2;  // the motion towards the next pose, and from the one before for the last
  o.cameras = 2;
  o.width = 160;
  o.height = 120;
  o.detail = 1;
  o.surface_truth = false;
  applyPreset(o, "realistic");
  setEffect(o, "scatter", false, "--disable");
  generateClip(o);
  std::ifstream f(o.out / "clip.yaml");
  const std::string yaml((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(yaml.find("preset: realistic"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("f_number: 5."), std::string::npos) << yaml;  // 5.6, or 5.59999…
  EXPECT_NE(yaml.find("full_well_e: 10500"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("scatter: ~"), std::string::npos) << "switched off: " << yaml;
  EXPECT_NE(yaml.find("gamma: 2.2"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("thin_prism: 0.0005"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("level: 0.03"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("speed_mm_s: 100"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("hair_per_cm2: 15"), std::string::npos) << yaml;
}

}  // namespace
}  // namespace handscan::sim
