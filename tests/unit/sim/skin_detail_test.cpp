// The skin's surface detail (simulator/skin_detail.h) against what it models: the hairs as many
// as their density over the hairy skin and covering as much of it as their number, length and
// width say, however large the pixel; a crease as deep and as wide as its profile, its darkness
// kept when a pixel averages it; melanin absorbing blue more than red, less of it on the palm.
#include "simulator/skin_detail.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "sim_fixture.h"

namespace handscan::sim {
namespace {

using testing::defaultSkin;

// Points spread over the hairy triangles by area, with their triangles.
std::vector<std::pair<int, Eigen::Vector3f>> hairySamples(const SkinDetail& d, int count) {
  const TriangleMesh& mesh = defaultSkin().reference();
  std::vector<double> area(mesh.triangles.size(), 0);
  for (size_t t = 0; t < mesh.triangles.size(); ++t)
    if (d.hairy(static_cast<int>(t))) {
      const auto& tri = mesh.triangles[t];
      area[t] = 0.5 * (mesh.vertices[tri[1]] - mesh.vertices[tri[0]])
                          .cross(mesh.vertices[tri[2]] - mesh.vertices[tri[0]])
                          .norm();
    }
  std::mt19937_64 rng(5);
  std::discrete_distribution<int> pick(area.begin(), area.end());
  std::uniform_real_distribution<float> unit(0, 1);
  std::vector<std::pair<int, Eigen::Vector3f>> out;
  for (int i = 0; i < count; ++i) {
    const int t = pick(rng);
    const auto& tri = mesh.triangles[t];
    float u = unit(rng), v = unit(rng);
    if (u + v > 1) u = 1 - u, v = 1 - v;
    out.emplace_back(t, mesh.vertices[tri[0]] +
                            u * (mesh.vertices[tri[1]] - mesh.vertices[tri[0]]) +
                            v * (mesh.vertices[tri[2]] - mesh.vertices[tri[0]]));
  }
  return out;
}

TEST(SkinDetail, HairsGrowAtTheirDensityAndCoverWhatTheirLengthAndWidthSay) {
  const SkinSurface s;
  const SkinDetail d(defaultSkin(), s);
  // The back of the hand and the proximal phalanges: of the order of 100 cm².
  ASSERT_GT(d.hairyAreaMm2(), 5000);
  const double per_cm2 = 100.0 * static_cast<double>(d.hairCount()) / d.hairyAreaMm2();
  const double sd = 100.0 * std::sqrt(static_cast<double>(d.hairCount())) / d.hairyAreaMm2();
  EXPECT_NEAR(per_cm2, s.hair_per_cm2, 4 * sd);
  EXPECT_NEAR(d.meanHairLengthMm(), s.hair_length_mm, 0.05 * s.hair_length_mm);
  // Hairs that do not cross cover ρ L w of the skin, whatever the pixel (a pixel averages each
  // hair over its footprint); within 20 %: hairs cross, and end where the skin curves away.
  const double expect =
      1 - std::exp(-s.hair_per_cm2 / 100.0 * d.meanHairLengthMm() * s.hair_width_mm);
  const auto samples = hairySamples(d, 200000);
  // A pixel touches a hair within (w + f) / 2 of its axis: of Poisson lines, 1 − e^(−ρ L (w + f))
  // of the skin, and the hairs cover 1 − e^(−ρ L w) of it on average, however large the pixel.
  const double rho_l = s.hair_per_cm2 / 100.0 * d.meanHairLengthMm();
  for (const float footprint : {0.02f, 0.2f, 0.4f}) {
    double sum = 0;
    int touched = 0;
    for (const auto& [t, p] : samples) {
      const double c = d.hairCoverage(t, p, footprint);
      sum += c;
      touched += c > 0;
    }
    const double mean = sum / static_cast<double>(samples.size());
    const double share = touched / static_cast<double>(samples.size());
    const double share_expect = 1 - std::exp(-rho_l * (s.hair_width_mm + footprint));
    std::printf("pixel %.2f mm: hairs cover %.4f of the skin (ρ L w = %.4f), touch %.4f (%.4f)\n",
                footprint, mean, expect, share, share_expect);
    EXPECT_NEAR(mean, expect, 0.2 * expect) << footprint;
    EXPECT_NEAR(share, share_expect, 0.2 * share_expect) << footprint;
  }
  // Hairs grow where the seed puts them.
  SkinSurface other = s;
  other.seed = 2;
  const SkinDetail e(defaultSkin(), other);
  int differ = 0;
  for (const auto& [t, p] : samples)
    differ += (d.hairCoverage(t, p, 0.1f) > 0) != (e.hairCoverage(t, p, 0.1f) > 0);
  EXPECT_GT(differ, 100);
}

// A palmar point of segment M2 near its proximal joint, in M2's frame and the world's.
struct JointFrame {
  int triangle = -1;
  Eigen::Isometry3d world_from_segment;
  double half_thickness = 0;
};
JointFrame middleFingerPip() {
  const SkinModel& skin = defaultSkin();
  const int m2 = skin.hand().segmentIndex("M2");
  JointFrame j;
  j.world_from_segment = skin.hand().segments()[m2].reference;
  j.half_thickness = skin.hand().segments()[m2].half_thickness;
  const auto& tris = skin.reference().triangles;
  for (size_t t = 0; t < tris.size() && j.triangle < 0; ++t)
    if (skin.vertexSegment()[tris[t][0]] == m2) j.triangle = static_cast<int>(t);
  return j;
}

TEST(SkinDetail, ACreaseIsAsDeepAndAsWideAsItsProfileAndAPixelKeepsItsDarkness) {
  const SkinSurface s;
  const SkinDetail d(defaultSkin(), s);
  const JointFrame j = middleFingerPip();
  ASSERT_GE(j.triangle, 0);
  // Along the finger on the palm's side (−z), 0.5 of its half thickness below the axis.
  const double z = -0.5 * j.half_thickness;
  auto at = [&](double x, float footprint) {
    const Eigen::Vector3f p = (j.world_from_segment * Eigen::Vector3d(x, 0, z)).cast<float>();
    return d.creaseDarkening(j.triangle, p, footprint);
  };
  // The two flexor lines ±0.8 mm from the joint, each crease_depth deep; half as deep half the
  // FWHM away (the other line's tail adds a little).
  EXPECT_NEAR(at(0.8, 1e-3f), s.crease_depth, 0.01);
  EXPECT_NEAR(at(-0.8, 1e-3f), s.crease_depth, 0.01);
  EXPECT_NEAR(at(0.8 + s.crease_width_mm / 2, 1e-3f), s.crease_depth / 2, 0.01);
  EXPECT_LT(at(0, 1e-3f), 0.01) << "between the lines";
  EXPECT_LT(at(3, 1e-3f), 1e-3) << "away from the joint";
  // A pixel of 0.3 mm averages the line: shallower and wider, its integral the same.
  double sharp = 0, wide = 0;
  for (double x = 0; x < 2; x += 0.001) {
    sharp += at(x, 1e-3f) * 0.001;
    wide += at(x, 0.3f) * 0.001;
  }
  EXPECT_NEAR(wide, sharp, 0.01 * sharp);
  const double sigma = s.crease_width_mm / 2.3548;
  EXPECT_NEAR(at(0.8, 0.3f), s.crease_depth * sigma / std::sqrt(sigma * sigma + 0.09 / 12), 0.005)
      << "the line's Gaussian widened by the pixel's box";
  EXPECT_NEAR(sharp, s.crease_depth * s.crease_width_mm / 2.3548 * std::sqrt(2 * M_PI),
              0.01 * sharp)
      << "a Gaussian line of its FWHM";
  // On the back of the finger: wrinkles every wrinkle_spacing_mm, fading away from the joint.
  auto back = [&](double x) {
    const Eigen::Vector3f p =
        (j.world_from_segment * Eigen::Vector3d(x, 0, 0.5 * j.half_thickness)).cast<float>();
    return d.creaseDarkening(j.triangle, p, 1e-3f);
  };
  EXPECT_NEAR(back(s.wrinkle_spacing_mm), s.wrinkle_depth * (1 - s.wrinkle_spacing_mm / 4), 0.01);
  EXPECT_LT(back(1.5 * s.wrinkle_spacing_mm), 0.01);
  EXPECT_NEAR(back(0), s.wrinkle_depth, 0.01);
}

TEST(SkinDetail, MelaninAbsorbsBlueMoreThanRedAndLessOfItIsOnThePalm) {
  const SkinSurface s;
  const SkinDetail d(defaultSkin(), s);
  const TriangleMesh& mesh = defaultSkin().reference();
  double palm = 0, back = 0;
  int n_palm = 0, n_back = 0;
  for (size_t t = 0; t < mesh.triangles.size(); t += 7) {
    const int tri = static_cast<int>(t);
    const Eigen::Vector3f p = mesh.vertices[mesh.triangles[t][0]];
    const float m = d.melaninDensity(tri, 0, 0);  // at the triangle's first corner, p
    if (d.palm(tri) > 0.99f) palm += m, ++n_palm;
    if (d.palm(tri) < 0.01f) back += m, ++n_back;
    if (d.hairy(tri) || d.creaseDarkening(tri, p, 0.2f) > 0) continue;
    // Away from hair and creases the albedo is melanin's alone: exp(−d k) per channel.
    const Eigen::Vector3f a = d.albedo(tri, 0, 0, p, Eigen::Vector3f::Ones(), 0.2f);
    ASSERT_NEAR(std::log(a[0]), -m * s.melanin_absorption[2], 1e-4);  // red
    ASSERT_NEAR(std::log(a[2]), -m * s.melanin_absorption[0], 1e-4);  // blue
  }
  ASSERT_GT(n_palm, 100);
  ASSERT_GT(n_back, 100);
  std::printf("melanin density: back of the hand %.3f, palm %.3f (mean)\n", back / n_back,
              palm / n_palm);
  EXPECT_LT(palm / n_palm, back / n_back - 0.4 * s.melanin);
}

}  // namespace
}  // namespace handscan::sim
