// One-shot decoding: the triangulation of a camera pixel with a projector column against an
// analytic plane, through both devices' lens distortion; and the decoder on synthetic stripe
// images of planes with known labels, with an occlusion cut, a missing stripe and a spurious
// one.
#include "processing/oneshot/decode.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <vector>

#include "processing/oneshot/cross_check.h"
#include "tests/support/look_at.h"

namespace handscan {
namespace {

PinholeModel device(const Eigen::Vector3d& centre, double f, int w, int h, double k1) {
  PinholeModel m;
  m.width = w;
  m.height = h;
  m.K << f, 0, w / 2.0 - 0.5, 0, f, h / 2.0 - 0.5, 0, 0, 1;
  m.dist << k1, 0.02, 0, 0, 0;
  testing::lookAtOrigin(centre, &m);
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

// A scene of planes n·x = d, the nearest in front of the camera wins; `cut` columns and beyond
// see the second plane (an occlusion edge where the stripes jump).
struct Scene {
  PinholeModel camera, projector;
  StripePattern pattern;
  Eigen::Vector3d n = Eigen::AngleAxisd(0.35, Eigen::Vector3d::UnitY()) * Eigen::Vector3d::UnitZ();
  double d0 = 0, d1 = 15;         // plane offsets (mm); the second is nearer the camera
  int cut = 1 << 30;              // image column from which the second plane is seen
  bool empty_beyond_cut = false;  // or nothing: the first plane's silhouette
  // Surface point of pixel (u, v).
  Eigen::Vector3d point(double u, double v) const {
    const Eigen::Vector3d C = camera.center(), r = camera.pixelRay(u, v);
    const double d = u >= cut ? d1 : d0;
    return C + r * ((d - n.dot(C)) / n.dot(r));
  }
  double depth(double u, double v) const { return camera.toCamera(point(u, v)).z(); }
  int trueLabel(double u, double v) const {
    const auto p = projector.project(point(u, v));
    return static_cast<int>(
        std::lround((p->x() - pattern.stripeCenter(0)) / pattern.spec().period));
  }
};

// BayerRG8 image of the scene: ambient 20 plus the projector's light, sensor noise ±3; stripe
// `missing` unlit in rows [missing_rows), a spurious thin red stripe halfway after stripe
// `spurious` in rows [spurious_rows).
std::vector<uint8_t> renderScene(const Scene& s, int missing, std::pair<int, int> missing_rows,
                                 int spurious, std::pair<int, int> spurious_rows) {
  const int w = s.camera.width, h = s.camera.height;
  std::vector<uint8_t> img(static_cast<size_t>(w * h));
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> noise(-3, 3);
  const double period = s.pattern.spec().period;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (s.empty_beyond_cut && x >= s.cut) {
        img[static_cast<size_t>(y * w + x)] = static_cast<uint8_t>(20 + noise(rng));
        continue;
      }
      const auto p = s.projector.project(s.point(x, y));
      std::array<float, 3> rgb = s.pattern.rgb(p->x());
      const double k = (p->x() - s.pattern.stripeCenter(0)) / period;
      if (std::lround(k) == missing && y >= missing_rows.first && y < missing_rows.second)
        rgb = {0, 0, 0};
      const double extra = k - (spurious + 0.5);
      if (std::abs(extra) < 0.12 && y >= spurious_rows.first && y < spurious_rows.second)
        rgb = {static_cast<float>(0.5 + 0.5 * std::cos(M_PI * extra / 0.12)), 0, 0};
      const int ch = (y % 2 == 0) ? (x % 2 == 0 ? 0 : 1) : (x % 2 == 0 ? 1 : 2);
      img[static_cast<size_t>(y * w + x)] = static_cast<uint8_t>(
          std::clamp(20 + 200 * rgb[static_cast<size_t>(ch)] + noise(rng), 0.f, 255.f));
    }
  return img;
}

TEST(StripeDecoder, DecodesPlanesWithAnOcclusionCutAMissingAndASpuriousStripe) {
  Scene s;
  s.camera = device({270, 20, 480}, 3000, 800, 600, -0.05);
  s.projector = device({0, 0, 520}, 2000, 1280, 800, 0.02);
  s.cut = 520;
  // The stripes seen at the image centre, to place the disturbances on them.
  const int mid = s.trueLabel(300, 300);
  const int missing = mid - 6, spurious = mid + 4;
  const std::vector<uint8_t> img = renderScene(s, missing, {100, 220}, spurious, {380, 480});
  StripeDecoder decoder(s.camera, s.projector, s.pattern);
  const RangeImage r = decoder.decode(img.data(), 800, 600, PixelFormat::kBayerRG8);

  // Every labelled centre has its true label: none are guessed across the cut, around the
  // missing stripe or next to the spurious one.
  int labelled = 0, wrong = 0;
  for (const auto& c : r.centres) {
    if (c.label < 0) continue;
    ++labelled;
    if (c.label != s.trueLabel(c.u, c.v)) ++wrong;
  }
  EXPECT_GT(labelled, 4000);
  EXPECT_EQ(wrong, 0) << "of " << labelled;

  // Depth: decoded almost everywhere, each decoded pixel near the analytic planes.
  int decoded = 0, off = 0, near_cut = 0;
  double sum2 = 0;
  for (int y = 0; y < 600; ++y)
    for (int x = 0; x < 800; ++x) {
      const float z = r.depth.at<float>(y, x);
      if (!std::isfinite(z)) continue;
      ++decoded;
      EXPECT_GT(r.confidence.at<uint8_t>(y, x), 0);
      const double e = z - s.depth(x, y);
      if (std::abs(e) > 1)
        ++off;
      else
        sum2 += e * e;
      near_cut += std::abs(x - s.cut) < 3;
    }
  EXPECT_GT(decoded, 0.85 * 800 * 600);
  EXPECT_EQ(off, 0);
  EXPECT_LT(std::sqrt(sum2 / decoded), 0.1);
  // The cut is not bridged: no span interpolates from one plane to the other.
  EXPECT_LT(near_cut, 600 * 2);

  // Rows with the missing stripe: the stripes three away on either side are still decoded.
  auto labelledNear = [&](int label, int y0, int y1) {
    int k = 0;
    for (const auto& c : r.centres)
      k += c.label == label && c.v >= y0 && c.v < y1;
    return k;
  };
  EXPECT_GT(labelledNear(missing - 3, 120, 200), 30);
  EXPECT_GT(labelledNear(missing + 3, 120, 200), 30);
  EXPECT_GT(labelledNear(spurious - 2, 400, 460), 25);
  EXPECT_GT(labelledNear(spurious + 3, 400, 460), 25);
}

// A plane seen up to its silhouette, which cuts a stripe 0.3 of a period past its centre: the
// run's last span ends at that centre, and the pixels towards the stripe's flank, lit by its
// own light, are filled beyond it (end_reach); none past the silhouette, and each on the plane.
TEST(StripeDecoder, FillsBeyondARunsLastCentreOutToItsStripesFlank) {
  Scene s;
  s.camera = device({270, 20, 480}, 3000, 800, 600, -0.05);
  s.projector = device({0, 0, 520}, 2000, 1280, 800, 0.02);
  s.empty_beyond_cut = true;
  // The silhouette where row 300 sees 0.3 of a period past a stripe's centre, near column 520.
  const double period = s.pattern.spec().period;
  auto phase = [&](int x) {  // (s.cut not yet set: the plane's own point)
    const double k =
        (s.projector.project(s.point(x, 300))->x() - s.pattern.stripeCenter(0)) / period;
    return k - std::floor(k);
  };
  int cut = 520;
  while (std::abs(phase(cut) - 0.3) > 0.06)
    ++cut;
  s.cut = cut;
  const std::vector<uint8_t> img = renderScene(s, -100, {0, 0}, -100, {0, 0});
  DecodeOptions none;
  none.end_reach = 0;
  const RangeImage r0 = StripeDecoder(s.camera, s.projector, s.pattern, none)
                            .decode(img.data(), 800, 600, PixelFormat::kBayerRG8);
  const RangeImage r1 = StripeDecoder(s.camera, s.projector, s.pattern)
                            .decode(img.data(), 800, 600, PixelFormat::kBayerRG8);
  int rows = 0, past = 0, at_cut = 0, off = 0;
  double gap0 = 0, gap1 = 0;
  for (int y = 50; y < 550; ++y) {
    int last0 = -1, last1 = -1;
    for (int x = 0; x < 800; ++x) {
      if (std::isfinite(r0.depth.at<float>(y, x))) last0 = x;
      const float z = r1.depth.at<float>(y, x);
      if (!std::isfinite(z)) continue;
      last1 = x;
      past += x > s.cut;
      at_cut += x == s.cut;
      if (x < s.cut && std::abs(z - s.depth(x, y)) > 0.3) ++off;
    }
    if (last0 < 0 || last1 < 0) continue;
    ++rows;
    gap0 += s.cut - last0;
    gap1 += s.cut - last1;
  }
  ASSERT_GT(rows, 400);
  gap0 /= rows, gap1 /= rows;
  std::printf("pixels left undecoded before the silhouette: %.2f per row without, %.2f with\n",
              gap0, gap1);
  EXPECT_GT(gap0, 2.5) << "the last span ends at the last centre";
  // end_reach of the way out to the flank (here the silhouette), on 2×2 cells.
  EXPECT_GT(gap0 - gap1, 0.6 * DecodeOptions{}.end_reach * gap0) << "filled towards the flank";
  EXPECT_EQ(past, 0) << "nothing decoded in the dark past the silhouette";
  EXPECT_LT(at_cut, rows / 10);
  EXPECT_EQ(off, 0) << "pixels more than 0.3 mm off the plane";
}

// A step between two parallel planes where the stripes on the nearer one happen to follow on
// from the farther one's (consecutive labels, a span of about the usual width across the
// step): the span across is not filled, since its surface turns sharply from the spans on
// both sides. Without that rule (max_bend_deg 0) the same spans put pixels in the air between
// the planes, which the scene is built to show. Steps of both signs; cameras at a short
// baseline from the projector, where a small shift of the stripes is a deep step.
TEST(StripeDecoder, DoesNotFillASpanAcrossAStepWhoseStripesFollowOn) {
  for (const auto& [camera_x, shift] : {std::pair{40.0, 0.15}, std::pair{60.0, -0.3}}) {
    Scene s;
    s.camera = device({camera_x, 20, 520}, 3000, 800, 600, -0.05);
    s.projector = device({0, 0, 520}, 2000, 1280, 800, 0.02);
    s.cut = 400;
    // The second plane's offset that shifts the stripes at the cut by `shift` periods.
    Scene t = s;  // one copy, re-aimed for each offset tried
    auto index = [&](double d1, int cut) {
      t.d1 = d1;
      t.cut = cut;
      const auto p = t.projector.project(t.point(400, 300));
      return (p->x() - t.pattern.stripeCenter(0)) / t.pattern.spec().period;
    };
    const double k0 = index(0, 1 << 30);
    double best_error = 1e9;
    for (double d1 = -20; d1 <= 20; d1 += 0.01) {
      const double e = std::abs(index(d1, 0) - k0 - shift);
      if (e < best_error) best_error = e, s.d1 = d1;
    }
    ASSERT_LT(best_error, 0.01);
    SCOPED_TRACE("camera x " + std::to_string(camera_x) + ", step " + std::to_string(s.d1) + " mm");
    const std::vector<uint8_t> img = renderScene(s, -10, {0, 0}, -10, {0, 0});
    auto decodeWith = [&](double max_bend_deg, int* decoded, int* off, int* wrong) {
      DecodeOptions o;
      o.max_bend_deg = max_bend_deg;
      const RangeImage r = StripeDecoder(s.camera, s.projector, s.pattern, o)
                               .decode(img.data(), 800, 600, PixelFormat::kBayerRG8);
      *decoded = *off = *wrong = 0;
      for (int y = 0; y < 600; ++y)
        for (int x = 0; x < 800; ++x) {
          const float z = r.depth.at<float>(y, x);
          if (!std::isfinite(z)) continue;
          ++*decoded;
          *off += std::abs(z - s.depth(x, y)) > 1;
        }
      for (const auto& c : r.centres)
        *wrong += c.label >= 0 && c.label != s.trueLabel(c.u, c.v);
    };
    int decoded, off, wrong;
    decodeWith(0, &decoded, &off, &wrong);
    EXPECT_GT(off, 1000) << "without the rule, spans across the step are filled";
    EXPECT_EQ(wrong, 0) << "the labels are right on both planes";
    decodeWith(DecodeOptions{}.max_bend_deg, &decoded, &off, &wrong);
    EXPECT_EQ(off, 0);
    EXPECT_EQ(wrong, 0);
    EXPECT_GT(decoded, 0.9 * 800 * 600);
  }
}

// Centres from the midpoint of a stripe's flanks sit closer to the stripe's true centre than a
// parabola through its (flat, noisy) top: measured as the projector column at each centre
// against its label's, on a tilted plane.
TEST(StripeDecoder, CentresFromTheFlanksAreCloserThanFromThePeak) {
  Scene s;
  s.camera = device({270, 20, 480}, 3000, 800, 600, -0.05);
  s.projector = device({0, 0, 520}, 2000, 1280, 800, 0.02);
  const std::vector<uint8_t> img = renderScene(s, -10, {0, 0}, -10, {0, 0});
  auto centreRms = [&](double edge_level) {
    DecodeOptions o;
    o.centre_edge_level = edge_level;
    const RangeImage r = StripeDecoder(s.camera, s.projector, s.pattern, o)
                             .decode(img.data(), 800, 600, PixelFormat::kBayerRG8);
    double sum2 = 0;
    int n = 0;
    for (const auto& c : r.centres) {
      if (c.label < 0) continue;
      const auto p = s.projector.project(s.point(c.u, c.v));
      const double e = (p->x() - s.pattern.stripeCenter(c.label)) / s.pattern.spec().period;
      sum2 += e * e;
      ++n;
    }
    EXPECT_GT(n, 4000);
    return std::sqrt(sum2 / std::max(1, n));
  };
  const double peak = centreRms(0), flanks = centreRms(DecodeOptions{}.centre_edge_level);
  std::printf("centre error RMS (stripes): parabola through the peak %.4f, flanks %.4f\n", peak,
              flanks);
  EXPECT_LT(flanks, 0.9 * peak);
}

// The fast path (interpolated rays and light surfaces) agrees with the exact intersection.
TEST(StripeDecoder, DepthAgreesWithTheExactIntersection) {
  Scene s;
  s.camera = device({270, 20, 480}, 3000, 800, 600, -0.08);
  s.projector = device({0, 0, 520}, 2000, 1280, 800, 0.05);
  const std::vector<uint8_t> img = renderScene(s, -10, {0, 0}, -10, {0, 0});
  DecodeOptions o;
  o.projector_map = true;
  const RangeImage r = StripeDecoder(s.camera, s.projector, s.pattern, o)
                           .decode(img.data(), 800, 600, PixelFormat::kBayerRG8);
  int checked = 0;
  for (int y = 0; y < 600; y += 7)
    for (int x = 0; x < 800; x += 5) {
      const float z = r.depth.at<float>(y, x);
      if (!std::isfinite(z)) continue;
      const auto X = intersectColumn(s.camera, x, y, s.projector, r.projector.at<float>(y, x));
      ASSERT_TRUE(X.has_value());
      EXPECT_NEAR(z, s.camera.toCamera(*X).z(), 0.005) << x << "," << y;
      ++checked;
    }
  EXPECT_GT(checked, 8000);
}

// Three views of the same plane, each decoded with its stripe-curve map: a frame set for the
// cross-check.
struct ThreeViews {
  Scene base;  // its pattern outlives the decoders, which keep a reference to it
  std::vector<Scene> scenes;
  std::vector<std::unique_ptr<StripeDecoder>> decoders;
  std::vector<RangeImage> ranges;
  ThreeViews() : ranges(3) {
    base.projector = device({0, 0, 520}, 2000, 1280, 800, 0.02);
    scenes.assign(3, base);
    scenes[0].camera = device({270, 20, 480}, 3000, 800, 600, -0.05);
    scenes[1].camera = device({250, -60, 490}, 3000, 800, 600, -0.04);
    scenes[2].camera = device({-260, 30, 470}, 3000, 800, 600, -0.06);
    DecodeOptions o;
    o.curve_map = true;
    for (int k = 0; k < 3; ++k) {
      const std::vector<uint8_t> img = renderScene(scenes[k], -10, {0, 0}, -10, {0, 0});
      decoders.push_back(
          std::make_unique<StripeDecoder>(scenes[k].camera, base.projector, base.pattern, o));
      decoders.back()->decode(img.data(), 800, 600, PixelFormat::kBayerRG8, &ranges[k]);
    }
  }
  std::vector<const StripeDecoder*> decoderPointers() const {
    return {decoders[0].get(), decoders[1].get(), decoders[2].get()};
  }
  std::vector<RangeImage*> rangePointers() { return {&ranges[0], &ranges[1], &ranges[2]}; }
};

// Three views of a plane; the right part of the first decoded with labels two stripes off (as
// when a region's labels come from the wrong neighbours). The other views see the plane where
// that region's surface is not: the cross-check takes those labels away (the other views may
// give the right ones back), and leaves the left part alone.
TEST(CrossCheck, RejectsCurvesWhoseSurfaceTheOtherViewsContradict) {
  ThreeViews v;
  const std::vector<Scene>& scenes = v.scenes;
  std::vector<std::unique_ptr<StripeDecoder>>& decoders = v.decoders;
  std::vector<RangeImage>& ranges = v.ranges;
  // Curves that reach into the right part, shifted.
  std::set<int> shifted;
  for (const auto& c : ranges[0].centres)
    if (c.label >= 0 && c.u > 480) shifted.insert(c.curve);
  ASSERT_GT(shifted.size(), 10u);
  std::map<int, int> original;
  for (auto& c : ranges[0].centres)
    if (shifted.count(c.curve)) original[c.curve] = c.label, c.label += 2;
  decoders[0]->fill(&ranges[0]);
  auto wrongPixels = [&] {
    int wrong = 0;
    for (int y = 0; y < 600; ++y)
      for (int x = 0; x < 800; ++x) {
        const float z = ranges[0].depth.at<float>(y, x);
        wrong += std::isfinite(z) && std::abs(z - scenes[0].depth(x, y)) > 1;
      }
    return wrong;
  };
  ASSERT_GT(wrongPixels(), 1000);
  const int decoded = cv::countNonZero(ranges[0].confidence);

  const CrossCheckStats stats = crossCheck(v.decoderPointers(), v.rangePointers());
  EXPECT_EQ(wrongPixels(), 0);
  int kept = 0, left = 0;
  for (const auto& c : ranges[0].centres) {
    if (shifted.count(c.curve) && c.label != -1) {  // rejected, or given back its own label
      EXPECT_EQ(c.label, original[c.curve]) << "curve " << c.curve;
    }
    if (!shifted.count(c.curve) && c.u < 400) {
      ++left;
      kept += c.label >= 0;
    }
  }
  EXPECT_GT(kept, left * 9 / 10) << "the correct curves keep their labels";
  EXPECT_LE(static_cast<size_t>(stats.rejected), shifted.size() + 2);
  EXPECT_GT(cv::countNonZero(ranges[0].confidence), decoded / 2);
}

// Curves that lost their labels in one view (as a marker or a short run leaves them) get them
// back from the other views' surfaces, each the label it had, and no curve a wrong one.
TEST(CrossCheck, LabelsCurvesFromTheOtherViews) {
  ThreeViews v;
  std::vector<std::unique_ptr<StripeDecoder>>& decoders = v.decoders;
  std::vector<RangeImage>& ranges = v.ranges;
  std::map<int, int> truth;  // curve -> its label, for the curves in the middle of view 0
  for (auto& c : ranges[0].centres)
    if (c.label >= 0 && c.u > 300 && c.u < 500) truth[c.curve] = c.label;
  for (auto& c : ranges[0].centres)
    if (truth.count(c.curve)) c.label = -1;
  ASSERT_GT(truth.size(), 10u);
  decoders[0]->fill(&ranges[0]);
  CrossCheckOptions x;
  x.pixels = false;
  const CrossCheckStats stats = crossCheck(v.decoderPointers(), v.rangePointers(), x);
  int back = 0;
  for (const auto& c : ranges[0].centres) {
    if (!truth.count(c.curve) || c.label < 0) continue;
    EXPECT_EQ(c.label, truth[c.curve]) << "curve " << c.curve;
    ++back;
  }
  EXPECT_GE(stats.transferred, static_cast<int>(truth.size()) * 8 / 10);
  EXPECT_GT(back, 0);
}

// Pixel by pixel: a patch of the first view's depths moved 6 mm towards its camera (as where a
// span is filled across two surfaces) floats in front of the plane the other views see, and is
// cleared, and so is one moved 200 mm (out of the set's box); a patch moved away (behind the
// surface, hidden from the others) cannot be told and stays; every other pixel stays.
// The same where no view decoded the surface: a band of the plane unlabelled in all three
// views. The other two views still see each stripe there (unlabelled centres of its colour
// where the right label puts the point); under a wrong label they would see one only by
// chance. Without that evidence (transfer_stripe_views 0) the band stays unlabelled.
TEST(CrossCheck, LabelsCurvesThatNoViewDecodedFromTheStripesTheOthersSee) {
  for (const int stripe_views : {0, 2}) {
    ThreeViews v;
    std::vector<std::map<int, int>> truth(3);  // per view: curve -> its label, in the band
    for (int k = 0; k < 3; ++k) {
      for (auto& c : v.ranges[k].centres)
        if (c.label >= 0 && std::abs(v.scenes[k].point(c.u, c.v).x()) < 15)
          truth[k][c.curve] = c.label;
      for (auto& c : v.ranges[k].centres)
        if (truth[k].count(c.curve)) c.label = -1;
      v.decoders[k]->fill(&v.ranges[k]);
    }
    ASSERT_GE(truth[0].size(), 10u);
    CrossCheckOptions x;
    x.pixels = false;
    x.transfer_stripe_views = stripe_views;
    crossCheck(v.decoderPointers(), v.rangePointers(), x);
    int back = 0, wrong = 0, total = 0;
    for (int k = 0; k < 3; ++k) {
      total += static_cast<int>(truth[k].size());
      std::set<int> seen;
      for (const auto& c : v.ranges[k].centres) {
        if (!truth[k].count(c.curve) || c.label < 0 || !seen.insert(c.curve).second) continue;
        ++back;
        wrong += c.label != truth[k][c.curve];
      }
    }
    std::printf("stripe views %d: %d of %d curves labelled again, %d wrong\n", stripe_views, back,
                total, wrong);
    EXPECT_EQ(wrong, 0) << "of " << back << " curves labelled again";
    if (stripe_views == 0)
      EXPECT_LT(back, total / 10) << "without the stripes, nothing says which label";
    else
      EXPECT_GE(back, total * 7 / 10) << "of " << total;
  }
}

TEST(CrossCheck, CarvesPixelsInFrontOfAnotherViewsSurface) {
  ThreeViews v;
  std::vector<RangeImage>& ranges = v.ranges;
  const cv::Rect front(380, 260, 40, 30), behind(300, 380, 40, 30), far_off(200, 200, 30, 30);
  std::vector<cv::Mat> before;
  for (const auto& r : ranges)
    before.push_back(r.depth.clone());
  ranges[0].depth(front) -= 6;
  ranges[0].depth(behind) += 6;
  ranges[0].depth(far_off) -= 200;  // out of the set's box, whatever the others see there
  const int in_front = cv::countNonZero(ranges[0].confidence(front));
  ASSERT_GT(in_front, 1000);

  const size_t removed = carveFreeSpace(v.decoderPointers(), v.rangePointers());
  EXPECT_EQ(cv::countNonZero(ranges[0].confidence(front)), 0);
  EXPECT_EQ(cv::countNonZero(ranges[0].confidence(far_off)), 0);
  EXPECT_EQ(cv::countNonZero(ranges[0].confidence(behind)),
            cv::countNonZero(before[0](behind) == before[0](behind)));  // non-NaN
  EXPECT_EQ(removed, static_cast<size_t>(in_front + 30 * 30));
  for (int k = 0; k < 3; ++k)
    for (int y = 0; y < 600; ++y)
      for (int x = 0; x < 800; ++x) {
        if (k == 0 &&
            (front.contains({x, y}) || behind.contains({x, y}) || far_off.contains({x, y})))
          continue;
        const float a = before[static_cast<size_t>(k)].at<float>(y, x);
        const float b = ranges[static_cast<size_t>(k)].depth.at<float>(y, x);
        ASSERT_EQ(std::isfinite(a), std::isfinite(b)) << "view " << k << " " << x << "," << y;
      }
}

}  // namespace
}  // namespace handscan
