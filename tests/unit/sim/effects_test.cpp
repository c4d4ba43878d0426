// The physical effects (simulator/effects.h) against their physics on synthetic scenes: a
// defocused edge against the thin-lens formula, diffraction by wavelength, the sensor's noise
// against its model, the fixed pattern, crosstalk, the scattering's modulation transfer against
// its kernel, lateral chromatic aberration and vignetting. Each expectation is computed here
// from the textbook formula, not with the simulator's own functions.
#include "simulator/effects.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <numeric>
#include <opencv2/core.hpp>
#include <vector>

#include "simulator/clip.h"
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

TEST(SimEffects, PresetsAndEffectsAreNamedAndTheClipRecordsThem) {
  ClipOptions o;
  applyPreset(o, "realistic");
  EXPECT_TRUE(o.lens && o.skin_scatter && o.sensor);
  setEffect(o, "lens", false, "--disable");
  EXPECT_FALSE(o.lens);
  applyPreset(o, "ideal");
  EXPECT_FALSE(o.lens || o.skin_scatter || o.sensor);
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
  o.poses = 1;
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
}

}  // namespace
}  // namespace handscan::sim
