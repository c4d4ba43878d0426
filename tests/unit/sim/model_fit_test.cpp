// The five-coefficient model's best fit of a lens with a thin prism (evaluation/model_fit.h),
// which `calibrate compare --clip` judges a calibration's σ against: without a prism it is the
// truth; with one it images points the true lens images better than the truth's own five
// coefficients do, and it is turned, the bias a calibration cannot avoid.
#include "evaluation/model_fit.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <random>

#include "simulator/clip.h"
#include "simulator/rig_layout.h"
#include "tests/support/temp_dir.h"

namespace handscan::sim {
namespace {

namespace fs = std::filesystem;

RigCalibration rig() {
  RigOptions ro;
  ro.cameras = 4;
  return makeRig(ro);
}

double rotationDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() * 180 / M_PI;
}

// Where the true lens images `world`: the pixel u whose prism-moved source is the five-
// coefficient model's pixel of the point (the renderer's thinPrismSource, inverted by fixed-point
// iteration: the prism moves a pixel by under a pixel).
Eigen::Vector2d trueImage(const LensModel& lens, const CameraCalibration& cam,
                          const Eigen::Vector3d& world) {
  const Eigen::Vector2d p = *cam.project(world);
  Eigen::Vector2d u = p;
  for (int i = 0; i < 50; ++i)
    u = p + (u - thinPrismSource(lens, cam, u.x(), u.y()));
  return u;
}

TEST(ModelFit, WithoutAPrismTheFitIsTheTruth) {
  const RigCalibration truth = rig();
  LensModel lens;
  lens.thin_prism = 0;
  const RigCalibration fit = fitFiveCoefficientModel(truth, lens, 1);
  ASSERT_EQ(fit.cameras.size(), truth.cameras.size());
  for (size_t c = 0; c < truth.cameras.size(); ++c) {
    const auto &f = fit.cameras[c], &t = truth.cameras[c];
    EXPECT_LT(rotationDeg(f.R, t.R), 1e-6) << t.name;
    EXPECT_LT((f.center() - t.center()).norm(), 1e-5) << t.name;
    EXPECT_LT((f.K - t.K).cwiseAbs().maxCoeff(), 1e-4) << t.name;
    EXPECT_EQ(f.name, t.name);
  }
}

TEST(ModelFit, HoldsTheTrueLensBetterThanTheTruthsOwnCoefficients) {
  const RigCalibration truth = rig();
  LensModel lens;  // effects.h's default prism, 5e-4
  const RigCalibration fit = fitFiveCoefficientModel(truth, lens, 7);
  std::mt19937_64 rng(3);
  for (size_t c = 0; c < truth.cameras.size(); ++c) {
    const CameraCalibration &t = truth.cameras[c], &f = fit.cameras[c];
    LensModel l = lens;
    l.thin_prism_angle = thinPrismAngle(7, c);
    // Points the fit was not fitted to: random pixels at random depths of the volume.
    std::uniform_real_distribution<double> U(40, t.width - 40), V(40, t.height - 40), Z(440, 600);
    double truth2 = 0, fit2 = 0;
    const int n = 400;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d n2 = t.normalised(U(rng), V(rng));
      const Eigen::Vector3d world =
          t.R.transpose() * (Eigen::Vector3d(n2.x(), n2.y(), 1) * Z(rng) - t.t);
      const Eigen::Vector2d u = trueImage(l, t, world);
      truth2 += (*t.project(world) - u).squaredNorm() / n;
      fit2 += (*f.project(world) - u).squaredNorm() / n;
    }
    const double s = lens.thin_prism, phi = l.thin_prism_angle;
    const double dp1 = f.dist(2) - t.dist(2), dp2 = f.dist(3) - t.dist(3);
    std::printf(
        "%s: the truth's coefficients miss the true lens by %.3f px RMS, the fit by %.4f; the fit "
        "turned by %.4f°, centre moved %.5f mm; p1, p2 moved by %.2e, %.2e (s sin φ, s cos φ: "
        "%.2e, %.2e)\n",
        t.name.c_str(), std::sqrt(truth2), std::sqrt(fit2), rotationDeg(f.R, t.R),
        (f.center() - t.center()).norm(), dp1, dp2, s * std::sin(phi), s * std::cos(phi));
    EXPECT_GT(std::sqrt(truth2), 0.05) << "the prism moves the image";
    EXPECT_LT(std::sqrt(fit2), 0.2 * std::sqrt(truth2)) << t.name;
    // The prism's r² shift, s r² towards φ, is what OpenCV's tangential terms (p1 = s sin φ,
    // p2 = s cos φ give s r² + 2s x² along x, 2s xy across) do less a turn of the camera by 2s
    // about the axis across φ (which adds 2s x (x, y), its constant part taken up by the
    // principal point): the fit turns the camera by 2s and keeps its centre. (The tangential
    // terms come out at about 0.8 s, the rest spread over the other coefficients.)
    const double along = dp1 * std::sin(phi) + dp2 * std::cos(phi),
                 across = -dp1 * std::cos(phi) + dp2 * std::sin(phi);
    EXPECT_LT(std::abs(across), 0.1 * along) << t.name << ": the tangential terms point along φ";
    EXPECT_GT(along, 0.6 * s) << t.name;
    EXPECT_LT(along, 1.1 * s) << t.name;
    EXPECT_NEAR(rotationDeg(f.R, t.R), 2 * lens.thin_prism * 180 / M_PI,
                0.05 * 2 * lens.thin_prism * 180 / M_PI)
        << t.name;
    EXPECT_LT((f.center() - t.center()).norm(), 0.01) << t.name;
  }
}

TEST(ModelFit, ReadsTheClipsLensAndSeed) {
  const testing::TempDir tmp("handscan_model_fit");
  const fs::path dir = tmp.path();
  fs::create_directories(dir / "truth");
  const RigCalibration truth = rig();
  saveRig(truth, dir / "truth" / "rig.yaml");
  auto clipYaml = [&](const std::string& models) {
    std::ofstream(dir / "clip.yaml") << "format: handscan-clip/1\nseed: 5\nmodels:\n" << models;
  };
  clipYaml("  lens:\n    thin_prism: 0.001\n    thin_prism_angle: per camera, from the seed\n");
  const auto fit = fitFiveCoefficientModel(dir);
  ASSERT_TRUE(fit.has_value());
  LensModel lens;
  lens.thin_prism = 0.001;
  const RigCalibration direct =
      fitFiveCoefficientModel(loadRig(dir / "truth" / "rig.yaml"), lens, 5);
  for (size_t c = 0; c < truth.cameras.size(); ++c)
    EXPECT_LT(rotationDeg(fit->cameras[c].R, direct.cameras[c].R), 1e-9);
  clipYaml("  lens: ~\n");
  EXPECT_FALSE(fitFiveCoefficientModel(dir).has_value()) << "no lens, nothing the model lacks";
  clipYaml("  lens:\n    thin_prism: 0\n");
  EXPECT_FALSE(fitFiveCoefficientModel(dir).has_value());
  clipYaml("  lens:\n    thin_prism: wide\n");
  try {
    fitFiveCoefficientModel(dir);
    ADD_FAILURE() << "a thin_prism that is no number was taken";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("models.lens.thin_prism"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'wide'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("clip.yaml"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace handscan::sim
