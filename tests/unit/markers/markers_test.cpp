// The marker stages against independent references: OpenCV's projectPoints and
// triangulatePoints for the geometry, Eigen's umeyama for the rigid fit, synthetic images with
// known dot centres for the detector; and the cases a user meets: occlusion, a marker one camera
// sees, two dots merging in an image, a segment with fewer than 3 markers.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "processing/markers/detect.h"
#include "processing/markers/labeller.h"
#include "processing/markers/rigid_fit.h"
#include "processing/markers/triangulate.h"

namespace handscan {
namespace {

// `n` cameras on a ring of radius 500 mm at two heights, looking at the origin, with lens
// distortion.
RigCalibration ringRig(int n) {
  RigCalibration rig;
  for (int i = 0; i < n; ++i) {
    CameraCalibration c;
    c.name = "cam_" + std::to_string(i);
    c.width = 1280;
    c.height = 1024;
    c.K << 1500, 0, 640.5, 0, 1502, 511.5, 0, 0, 1;
    c.dist << -0.12, 0.08, 0.0005, -0.0003, 0.01;
    const double a = 2 * M_PI * i / n;
    const Eigen::Vector3d centre(500 * std::cos(a), 500 * std::sin(a), i % 2 ? 150 : -120);
    const Eigen::Vector3d z = -centre.normalized();
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d y = z.cross(x);
    c.R.row(0) = x;
    c.R.row(1) = y;
    c.R.row(2) = z;
    c.t = -c.R * centre;
    rig.cameras.push_back(c);
  }
  return rig;
}

// OpenCV's projection, independent of ours.
Eigen::Vector2d cvProject(const CameraCalibration& c, const Eigen::Vector3d& x) {
  cv::Mat K, R, d;
  cv::eigen2cv(c.K, K);
  cv::eigen2cv(c.R, R);
  cv::Mat dist(1, 5, CV_64F);
  for (int k = 0; k < 5; ++k)
    dist.at<double>(k) = c.dist(k);
  cv::Mat rvec;
  cv::Rodrigues(R, rvec);
  const cv::Mat tvec = (cv::Mat_<double>(3, 1) << c.t.x(), c.t.y(), c.t.z());
  std::vector<cv::Point3d> in = {{x.x(), x.y(), x.z()}};
  std::vector<cv::Point2d> out;
  cv::projectPoints(in, rvec, tvec, K, dist, out);
  return {out[0].x, out[0].y};
}

TEST(Triangulation, MatchesOpenCvTriangulatePointsAndRecoversTruePoints) {
  const RigCalibration rig = ringRig(8);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-60, 60);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d X(u(rng), u(rng), u(rng));
    const auto& A = rig.cameras[0];
    const auto& B = rig.cameras[2];
    const Eigen::Vector2d pa = cvProject(A, X), pb = cvProject(B, X);
    // OpenCV: undistort to normalised coordinates, then the linear two-view solution.
    auto cvNormalised = [](const CameraCalibration& c, const Eigen::Vector2d& p) {
      cv::Mat K, dist(1, 5, CV_64F);
      cv::eigen2cv(c.K, K);
      for (int k = 0; k < 5; ++k)
        dist.at<double>(k) = c.dist(k);
      std::vector<cv::Point2d> in = {{p.x(), p.y()}}, out;
      cv::undistortPoints(
          in, out, K, dist, cv::noArray(), cv::noArray(),
          cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-14));
      return out[0];
    };
    auto P = [](const CameraCalibration& c) {
      cv::Mat m(3, 4, CV_64F);
      for (int r = 0; r < 3; ++r) {
        for (int k = 0; k < 3; ++k)
          m.at<double>(r, k) = c.R(r, k);
        m.at<double>(r, 3) = c.t(r);
      }
      return m;
    };
    const cv::Point2d na = cvNormalised(A, pa), nb = cvNormalised(B, pb);
    cv::Mat h;
    cv::triangulatePoints(P(A), P(B), std::vector<cv::Point2d>{na}, std::vector<cv::Point2d>{nb},
                          h);
    const Eigen::Vector3d cvX(h.at<double>(0) / h.at<double>(3), h.at<double>(1) / h.at<double>(3),
                              h.at<double>(2) / h.at<double>(3));
    Eigen::Vector3d ours = triangulateLinear({&A, &B}, {pa, pb});
    EXPECT_LT((ours - cvX).norm(), 1e-4) << "linear solution vs OpenCV";
    // With noise, the refinement over 8 views lands closer to the truth than two views do.
    std::normal_distribution<double> noise(0, 0.1);
    std::vector<const PinholeModel*> cams;
    std::vector<Eigen::Vector2d> px;
    for (const auto& c : rig.cameras) {
      cams.push_back(&c);
      px.push_back(cvProject(c, X) + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    Eigen::Vector3d x = triangulateLinear(cams, px);
    Eigen::Matrix3d cov;
    const double rms = refinePoint(cams, px, &x, &cov);
    EXPECT_LT((x - X).norm(), 0.05) << "8 views, 0.1 px noise";
    EXPECT_LT(rms, 0.3);
    EXPECT_GT(cov.trace(), 0);
  }
}

// A disk seen nearly edge-on is a line whose centroid slides along it (the skin it sits on hides
// part of it): such views are left out of a point enough round views see, and kept where they
// are needed.
TEST(Triangulation, LeavesEdgeOnViewsOutWhereRoundViewsSuffice) {
  const RigCalibration rig = ringRig(8);
  const Eigen::Vector3d X(5, -8, 12);
  auto views = [&](int round) {
    std::vector<std::vector<Blob2D>> det(rig.cameras.size());
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      Blob2D b;
      const Eigen::Vector2d p = cvProject(rig.cameras[c], X);
      const bool edge_on = static_cast<int>(c) >= round;
      // Edge-on: 1.2 px along the image's x, inside the 1.5 px outlier gate.
      b.u = p.x() + (edge_on ? 1.2 : 0);
      b.v = p.y();
      b.roundness = edge_on ? 0.15f : 0.9f;
      b.cells = 40;
      det[c].push_back(b);
    }
    return det;
  };
  const Triangulator tri(rig);
  // 5 round views of 8: the point from them alone, exact.
  std::vector<Marker3D> m = tri.solve(views(5));
  ASSERT_EQ(m.size(), 1u);
  EXPECT_LT((m[0].position - X).norm(), 1e-3);
  EXPECT_EQ(m[0].views.size(), 5u);
  for (const auto& [c, i] : m[0].views)
    EXPECT_LT(c, 5) << "an edge-on view was used";
  // 2 round views: too few alone; the edge-on ones stay, and the point is found.
  m = tri.solve(views(2));
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].views.size(), 8u);
  EXPECT_LT((m[0].position - X).norm(), 1.0);
}

TEST(RigidFit, AgreesWithEigenUmeyamaAndRefusesDegenerateSets) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-20, 20);
  std::normal_distribution<double> noise(0, 0.05);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d T =
        Eigen::Translation3d(u(rng), u(rng), u(rng)) *
        Eigen::AngleAxisd(u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
    std::vector<Eigen::Vector3d> from, to;
    Eigen::Matrix3Xd F(3, 5), G(3, 5);
    for (int i = 0; i < 5; ++i) {
      from.emplace_back(u(rng), u(rng), u(rng));
      to.push_back(T * from.back() + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      F.col(i) = from.back();
      G.col(i) = to.back();
    }
    const RigidFit f = fitRigid(from, to);
    ASSERT_TRUE(f.valid);
    const Eigen::Matrix4d ref = Eigen::umeyama(F, G, false);
    EXPECT_LT((f.transform.matrix() - ref).norm(), 1e-9);
    EXPECT_LT(f.rms_mm, 0.2);
  }
  EXPECT_FALSE(fitRigid({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}).valid) << "two points";
  EXPECT_FALSE(fitRigid({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 0, 0}, {0, 1, 0}, {0, 2, 0}}).valid)
      << "collinear";
}

// A BayerRG8 image: red/blue stripes on a dim background, and green dots (radius `r` px)
// rendered with 8×8 supersampling at sub-pixel centres.
cv::Mat bayerWithDots(const std::vector<cv::Point2d>& centres, double r, int green = 200) {
  const int W = 640, H = 480;
  cv::Mat img(H, W, CV_8U);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const bool red_site = y % 2 == 0 && x % 2 == 0, blue_site = y % 2 == 1 && x % 2 == 1;
      const bool red_stripe = (x / 9) % 2 == 0;
      int v = 14;
      if (red_site && red_stripe) v = 150;
      if (blue_site && !red_stripe) v = 120;
      if (!red_site && !blue_site) v = 30;  // green sites: skin is dim in green
      double cover = 0;
      for (const auto& c : centres)
        for (int sy = 0; sy < 8; ++sy)
          for (int sx = 0; sx < 8; ++sx) {
            const double dx = x - 0.5 + (sx + 0.5) / 8 - c.x, dy = y - 0.5 + (sy + 0.5) / 8 - c.y;
            cover += dx * dx + dy * dy <= r * r ? 1.0 / 64 : 0;
          }
      if (!red_site && !blue_site)
        v = static_cast<int>(v + cover * (green - v));
      else
        v = static_cast<int>(v * (1 - cover) + cover * 25);  // the dot hides the stripe
      img.at<uint8_t>(y, x) = static_cast<uint8_t>(std::clamp(v, 0, 255));
    }
  return img;
}

TEST(Detection, FindsSubPixelCentresAndRejectsMergedAndSaturatedDots) {
  const std::vector<cv::Point2d> dots = {
      {100.3, 80.7}, {300.55, 200.2}, {500.9, 400.45}, {50.1, 420.8}, {610.6, 30.3}};
  const cv::Mat img = bayerWithDots(dots, 6);
  const Detections d =
      detectMarkers(img.data, img.cols, img.rows, PixelFormat::kBayerRG8, DetectOptions{});
  ASSERT_EQ(d.blobs.size(), dots.size()) << "threshold " << d.threshold;
  for (const auto& c : dots) {
    double best = 1e9;
    for (const auto& b : d.blobs)
      best = std::min(best, std::hypot(b.u - c.x, b.v - c.y));
    EXPECT_LT(best, 0.08) << "dot at " << c.x << "," << c.y;
  }
  // Two touching dots are one elongated blob: rejected, not reported as a marker between them.
  const cv::Mat merged = bayerWithDots({{200, 200}, {211, 201}}, 6);
  const Detections m =
      detectMarkers(merged.data, merged.cols, merged.rows, PixelFormat::kBayerRG8, {});
  EXPECT_TRUE(m.blobs.empty());
  ASSERT_EQ(m.rejected.size(), 1u);
  EXPECT_EQ(m.rejected[0].reject, BlobReject::kElongated);
  // A clipped dot has no usable profile.
  const cv::Mat hot = bayerWithDots({{320, 240}}, 6, 255);
  const Detections s = detectMarkers(hot.data, hot.cols, hot.rows, PixelFormat::kBayerRG8, {});
  EXPECT_TRUE(s.blobs.empty());
  ASSERT_EQ(s.rejected.size(), 1u);
  EXPECT_EQ(s.rejected[0].reject, BlobReject::kSaturated);
}

TEST(Detection, FindsTheSameDotsInRgb8) {
  const std::vector<cv::Point2d> dots = {{120.4, 90.6}, {330.2, 250.8}, {520.7, 380.1}};
  const cv::Mat bayer = bayerWithDots(dots, 7);
  cv::Mat bgr, rgb;
  cv::cvtColor(bayer, bgr, cv::COLOR_BayerBG2BGR);  // OpenCV's name for an RGGB mosaic
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  const Detections d = detectMarkers(rgb.data, rgb.cols, rgb.rows, PixelFormat::kRGB8, {});
  ASSERT_EQ(d.blobs.size(), dots.size()) << "threshold " << d.threshold;
  for (const auto& c : dots) {
    double best = 1e9;
    for (const auto& b : d.blobs)
      best = std::min(best, std::hypot(b.u - c.x, b.v - c.y));
    EXPECT_LT(best, 0.15) << "dot at " << c.x << "," << c.y;  // demosaicking blurs the rim
  }
}

// Two segments, 4 markers each, and where the rig sees them.
HandModel twoSegments() {
  SegmentSpec palm{"palm", -1, {}, true, Eigen::Isometry3d::Identity()};
  palm.markers = {
      {"p1", {0, 0, 10}}, {"p2", {30, 5, 10}}, {"p3", {10, 35, 10}}, {"p4", {40, 40, 8}}};
  SegmentSpec finger{"finger", 0, {}, true, Eigen::Isometry3d::Identity()};
  finger.reference.translation() = Eigen::Vector3d(60, 20, 0);
  finger.markers = {{"f1", {8, 0, 7}}, {"f2", {18, 3, 7}}, {"f3", {28, -2, 6}}, {"f4", {22, 6, 8}}};
  return HandModel({palm, finger});
}

struct Scene {
  std::vector<Eigen::Vector3d> points;  // world, model order (palm then finger)
  std::vector<std::vector<Blob2D>> detections;
};

// `pose`: world ← palm; the finger flexed by `flex` about its joint (y axis).
Scene scene(const RigCalibration& rig, const HandModel& model, const Eigen::Isometry3d& pose,
            double flex) {
  Scene s;
  const auto& segs = model.segments();
  const Eigen::Isometry3d finger =
      pose * segs[1].reference * Eigen::AngleAxisd(flex, Eigen::Vector3d::UnitY());
  for (const auto& m : segs[0].markers)
    s.points.push_back(pose * m.position);
  for (const auto& m : segs[1].markers)
    s.points.push_back(finger * m.position);
  s.detections.resize(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    for (const auto& p : s.points) {
      Blob2D b;
      const Eigen::Vector2d px = cvProject(rig.cameras[c], p);
      b.u = px.x();
      b.v = px.y();
      s.detections[c].push_back(b);
    }
  return s;
}

int labelOf(const Labelling& l, const std::vector<Marker3D>& m, const Eigen::Vector3d& truth) {
  for (size_t i = 0; i < m.size(); ++i)
    if ((m[i].position - truth).norm() < 0.5) return l.segment[i] * 10 + l.marker[i];
  return -1;
}

TEST(MarkerPipeline, LabelsThroughMotionOcclusionMergingAndFewMarkers) {
  const RigCalibration rig = ringRig(8);
  const HandModel model = twoSegments();
  const Triangulator tri(rig);
  Labeller labeller(model);
  Eigen::Isometry3d pose = Eigen::Translation3d(-20, -10, 0) * Eigen::Isometry3d::Identity();

  // First frame, near the reference pose: everything labelled, both segments valid.
  Scene s = scene(rig, model, pose, 0.1);
  std::vector<Marker3D> m = tri.solve(s.detections);
  Labelling l = labeller.label(m);
  ASSERT_EQ(m.size(), 8u);
  for (size_t k = 0; k < 8; ++k)
    EXPECT_EQ(labelOf(l, m, s.points[k]), static_cast<int>(k < 4 ? k : 10 + k - 4)) << k;
  EXPECT_TRUE(l.segments[0].valid && l.segments[1].valid);

  // A big move and a flexed finger: found again by the rigid-body and joint searches.
  pose = Eigen::Translation3d(15, 25, 10) * Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ());
  s = scene(rig, model, pose, 0.9);
  m = tri.solve(s.detections, labeller.predictedMarkers());
  l = labeller.label(m);
  for (size_t k = 0; k < 8; ++k)
    EXPECT_EQ(labelOf(l, m, s.points[k]), static_cast<int>(k < 4 ? k : 10 + k - 4)) << k;
  const Eigen::Isometry3d finger_truth =
      pose * model.segments()[1].reference * Eigen::AngleAxisd(0.9, Eigen::Vector3d::UnitY());
  EXPECT_LT((l.segments[1].world_from_segment.translation() - finger_truth.translation()).norm(),
            0.01);

  // Marker f2 seen by one camera only (occluded in the others): not reconstructed, not forced;
  // the finger still has 3 markers and stays valid.
  s = scene(rig, model, pose, 0.8);
  for (size_t c = 1; c < rig.cameras.size(); ++c)
    s.detections[c].erase(s.detections[c].begin() + 5);
  m = tri.solve(s.detections, labeller.predictedMarkers());
  l = labeller.label(m);
  EXPECT_EQ(m.size(), 7u);

  EXPECT_EQ(labelOf(l, m, s.points[5]), -1);
  EXPECT_TRUE(l.segments[1].valid);
  EXPECT_EQ(l.segments[1].markers, 3);

  // Two markers merging in one camera's image (a blob between them, had the detector not
  // rejected it): an outlier view, dropped; both markers still exact.
  s = scene(rig, model, pose, 0.8);
  Blob2D& a = s.detections[3][4];
  const Blob2D& b = s.detections[3][6];
  a.u = (a.u + b.u) / 2;
  a.v = (a.v + b.v) / 2;
  s.detections[3].erase(s.detections[3].begin() + 6);
  m = tri.solve(s.detections, labeller.predictedMarkers());
  l = labeller.label(m);
  for (size_t k : {4u, 6u}) {
    EXPECT_EQ(labelOf(l, m, s.points[k]), static_cast<int>(10 + k - 4)) << k;
  }
  for (const auto& x : m)
    for (const auto& [c, i] : x.views)
      EXPECT_FALSE(c == 3 && i == 4) << "the merged detection was used";

  // The finger with 2 markers left: invalid, said so; the palm unaffected. Then back.
  s = scene(rig, model, pose, 0.7);
  for (auto& cam : s.detections)
    cam.erase(cam.begin() + 6, cam.end());
  m = tri.solve(s.detections, labeller.predictedMarkers());
  l = labeller.label(m);
  EXPECT_FALSE(l.segments[1].valid);
  EXPECT_LT(l.segments[1].markers, 3);
  EXPECT_TRUE(l.segments[0].valid);
  s = scene(rig, model, pose, 0.6);
  m = tri.solve(s.detections, labeller.predictedMarkers());
  l = labeller.label(m);
  EXPECT_TRUE(l.segments[1].valid) << "recovers after occlusion";
  for (size_t k = 0; k < 8; ++k)
    EXPECT_EQ(labelOf(l, m, s.points[k]), static_cast<int>(k < 4 ? k : 10 + k - 4)) << k;
}

}  // namespace
}  // namespace handscan
