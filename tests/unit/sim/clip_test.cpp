// End-to-end checks of a generated clip, run in one process (ctest: sim_clip) so the clip is
// rendered once. The independent references: OpenCV's own FileStorage and projectPoints.
#include "simulator/clip.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/hand_model.h"
#include "core/npy.h"
#include "sim_fixture.h"
#include "simulator/motion.h"
#include "tests/support/csv.h"
#include "tests/support/temp_dir.h"

namespace handscan::sim {
namespace {

namespace fs = std::filesystem;

struct TruthMarker {
  int pose;
  std::string segment, name;
  Eigen::Vector3d p;
};

// Ericson, Real-Time Collision Detection, 5.1.5: closest point on triangle abc to p.
Eigen::Vector3d closestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const double denom = 1 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// Brute-force distance from p to a mesh (triangles with a vertex within `reach` of p).
double distanceToMesh(const TriangleMesh& m, const Eigen::Vector3d& p, double reach) {
  double best = 1e9;
  for (const auto& t : m.triangles) {
    const Eigen::Vector3d a = m.vertices[t[0]].cast<double>();
    if ((a - p).squaredNorm() > reach * reach) continue;
    const Eigen::Vector3d q =
        closestOnTriangle(p, a, m.vertices[t[1]].cast<double>(), m.vertices[t[2]].cast<double>());
    best = std::min(best, (q - p).norm());
  }
  return best;
}

class SimClip : public ::testing::Test {
 protected:
  // 800×600, a quarter of the rig's pixels (10 s to render against 50): the checks hold at the
  // clip's own resolution. The marker dots' centroids: median 0.120 px, P95 0.263, max 0.451
  // here; 0.086, 0.184 and 0.338 px at 1600×1200.
  static constexpr int kPoses = 2, kWidth = 800, kHeight = 600;
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("handscan_clip_" + std::to_string(::getpid()));
    ClipOptions o;
    o.out = dir_;
    o.poses = kPoses;
    o.width = kWidth;
    o.height = kHeight;
    o.force = true;
    summary_ = generateClip(o);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  static fs::path dir_;
  static ClipSummary summary_;
};
fs::path SimClip::dir_;
ClipSummary SimClip::summary_;

TEST_F(SimClip, HasEveryFileOfTheLayout) {
  for (const char* f : {"rig.yaml", "hand.yaml", "clip.yaml", "pattern.png", "truth/segments.csv",
                        "truth/markers.csv", "truth/joints.csv"})
    EXPECT_TRUE(fs::is_regular_file(dir_ / f)) << f;
  for (int k = 0; k < kPoses; ++k) {
    char pose[16];
    std::snprintf(pose, sizeof pose, "pose_%04d", k);
    int frames = 0;
    for (const auto& e : fs::directory_iterator(dir_ / "frames" / pose)) {
      const cv::Mat img = cv::imread(e.path().string(), cv::IMREAD_UNCHANGED);
      EXPECT_EQ(img.type(), CV_8UC1) << "BayerRG8 as 8-bit single-channel PNG";
      EXPECT_EQ(img.cols, kWidth);
      ++frames;
    }
    EXPECT_EQ(frames, 39);
    EXPECT_TRUE(fs::is_regular_file(dir_ / "truth/surface" / (std::string(pose) + ".ply")));
    int depth = 0;
    for (const auto& e : fs::directory_iterator(dir_ / "truth/depth" / pose)) {
      const FloatImage d = readNpy(e.path());
      EXPECT_EQ(d.rows, kHeight);
      EXPECT_EQ(d.cols, kWidth);
      ++depth;
    }
    EXPECT_EQ(depth, 10) << "one depth map per scanner camera";
  }
  EXPECT_FALSE(fs::exists(dir_.string() + ".partial-" + std::to_string(::getpid())));
}

TEST_F(SimClip, HandYamlMarkersCarriedByTruthSegmentsGiveTruthMarkers) {
  const HandModel hand = HandModel::load(dir_ / "hand.yaml");
  ASSERT_EQ(hand.segments().size(), 18u);
  ASSERT_EQ(hand.markerCount(), 72u);
  std::string header;
  const auto segs = handscan::testing::csvRows(dir_ / "truth/segments.csv", &header);
  EXPECT_EQ(header, "pose,segment,qw,qx,qy,qz,tx,ty,tz");
  ASSERT_EQ(segs.size(), 18u * kPoses);
  std::map<std::pair<int, std::string>, Eigen::Isometry3d> T;
  for (const auto& r : segs) {
    const Eigen::Quaterniond q(std::stod(r[2]), std::stod(r[3]), std::stod(r[4]), std::stod(r[5]));
    EXPECT_GE(q.w(), 0) << "quaternions are stored with w >= 0";
    EXPECT_NEAR(q.norm(), 1.0, 1e-7);
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.linear() = q.normalized().toRotationMatrix();
    t.translation() = Eigen::Vector3d(std::stod(r[6]), std::stod(r[7]), std::stod(r[8]));
    T[{std::stoi(r[0]), r[1]}] = t;
  }
  const auto markers = handscan::testing::csvRows(dir_ / "truth/markers.csv", &header);
  EXPECT_EQ(header, "pose,segment,marker,x,y,z");
  ASSERT_EQ(markers.size(), 72u * kPoses);
  double worst = 0;
  for (const auto& r : markers) {
    const auto& seg = hand.segments()[hand.segmentIndex(r[1])];
    const auto it = std::find_if(seg.markers.begin(), seg.markers.end(),
                                 [&](const MarkerSpec& m) { return m.name == r[2]; });
    ASSERT_NE(it, seg.markers.end()) << r[2];
    const Eigen::Vector3d p = T[{std::stoi(r[0]), r[1]}] * it->position;
    worst = std::max(
        worst, (p - Eigen::Vector3d(std::stod(r[3]), std::stod(r[4]), std::stod(r[5]))).norm());
  }
  EXPECT_LT(worst, 1e-5) << "mm";
}

// The renderer, the calibration file and OpenCV agree on conventions: each visible truth
// marker, projected by cv::projectPoints from rig.yaml as cv::FileStorage reads it, lands on
// the rendered green dot's centroid.
TEST_F(SimClip, RenderedMarkerDotsSitWhereOpenCvProjectsTheTruthMarkers) {
  cv::FileStorage fs((dir_ / "rig.yaml").string(), cv::FileStorage::READ);
  const cv::FileNode cams = fs["cameras"];
  ASSERT_EQ(cams.size(), 39u);
  std::string header;
  const auto rows = handscan::testing::csvRows(dir_ / "truth/markers.csv", &header);

  // Visibility needs the posed scene: rebuild it the way the clip did.
  const SkinModel& skin = testing::defaultSkin();
  SceneRenderer renderer;
  std::vector<double> errors;
  std::map<std::string, int> views_pose0;
  for (int k = 0; k < kPoses; ++k) {
    const HandPose pose = scriptedPose(skin.hand(), "mixed", k, kPoses, 1);
    const PosedSkin posed = skin.pose(pose);
    renderer.setScene(posed.mesh, posed.normals, skin.reference().vertices, skin.markerDisks(pose));
    std::vector<cv::Point3d> pts;
    std::vector<const SimMarker*> sims;
    for (const auto& r : rows)
      if (std::stoi(r[0]) == k) {
        pts.emplace_back(std::stod(r[3]), std::stod(r[4]), std::stod(r[5]));
        for (const auto& m : skin.markers())
          if (m.name == r[2]) sims.push_back(&m);
      }
    ASSERT_EQ(sims.size(), 72u);
    for (size_t c = 0; c < cams.size(); ++c) {
      cv::Mat K, dist, R, t, rvec;
      cams[static_cast<int>(c)]["K"] >> K;
      cams[static_cast<int>(c)]["dist"] >> dist;
      cams[static_cast<int>(c)]["R"] >> R;
      cams[static_cast<int>(c)]["t"] >> t;
      const std::string name = cams[static_cast<int>(c)]["name"];
      const int W = cams[static_cast<int>(c)]["width"], H = cams[static_cast<int>(c)]["height"];
      cv::Rodrigues(R, rvec);
      std::vector<cv::Point2d> proj;
      cv::projectPoints(pts, rvec, t, K, dist, proj);
      char pose_dir[16];
      std::snprintf(pose_dir, sizeof pose_dir, "pose_%04d", k);
      const cv::Mat img =
          cv::imread((dir_ / "frames" / pose_dir / (name + ".png")).string(), cv::IMREAD_UNCHANGED);
      ASSERT_FALSE(img.empty());
      const Eigen::Matrix3d Re =
          Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R.ptr<double>());
      const Eigen::Vector3d te(t.at<double>(0), t.at<double>(1), t.at<double>(2));
      const Eigen::Vector3d center = -Re.transpose() * te;
      const double radius_px = 2.0 * K.at<double>(0, 0) / (center.norm());
      for (size_t i = 0; i < pts.size(); ++i) {
        const SimMarker& m = *sims[i];
        const Eigen::Vector3d p(pts[i].x, pts[i].y, pts[i].z);
        const Eigen::Matrix3d rot =
            pose.world_from_segment[m.segment].linear() *
            skin.hand().segments()[m.segment].reference.linear().transpose();
        const Eigen::Vector3d n = rot * m.reference_normal;
        const Eigen::Vector3d to_cam = (center - p).normalized();
        const bool in_image =
            proj[i].x > 0 && proj[i].y > 0 && proj[i].x < W - 1 && proj[i].y < H - 1;
        if (k == 0 && in_image && n.dot(to_cam) > 0.2 && renderer.visible(p + 0.05 * n, center))
          ++views_pose0[m.name];
        if (n.dot(to_cam) < 0.4) continue;
        const double margin = 3 * radius_px;
        if (proj[i].x < margin || proj[i].y < margin || proj[i].x > W - margin ||
            proj[i].y > H - margin)
          continue;
        bool clear = renderer.visible(p + 0.05 * n, center);
        const Eigen::Vector3d u = n.unitOrthogonal(), v = n.cross(u);
        for (int a = 0; a < 12 && clear; ++a) {
          const Eigen::Vector3d rim =
              p + 2.2 * (std::cos(a * M_PI / 6) * u + std::sin(a * M_PI / 6) * v);
          clear = renderer.visible(rim + 0.05 * n, center);
        }
        if (!clear) continue;
        bool alone = true;  // no other marker's dot in the measuring window
        for (size_t j = 0; j < pts.size() && alone; ++j)
          if (j != i && std::hypot(proj[j].x - proj[i].x, proj[j].y - proj[i].y) < 3.0 * radius_px)
            alone = false;
        if (!alone) continue;
        // Centroid of the green samples of the RGGB mosaic in a disk around the projection.
        const double reach = 1.5 * radius_px;
        const int win = static_cast<int>(std::ceil(reach));
        const int cx = static_cast<int>(std::lround(proj[i].x)),
                  cy = static_cast<int>(std::lround(proj[i].y));
        double peak = 0;
        for (int y = cy - win; y <= cy + win; ++y)
          for (int x = cx - win; x <= cx + win; ++x)
            if ((x + y) % 2) peak = std::max(peak, static_cast<double>(img.at<uint8_t>(y, x)));
        ASSERT_GT(peak, 120) << m.name << " in " << name << " pose " << k << ": no green dot";
        double sw = 0, sx = 0, sy = 0;
        for (int y = cy - win; y <= cy + win; ++y)
          for (int x = cx - win; x <= cx + win; ++x) {
            if ((x + y) % 2 == 0) continue;  // green sites of RGGB: (even, odd) and (odd, even)
            if (std::hypot(x - proj[i].x, y - proj[i].y) > reach) continue;
            const double g = img.at<uint8_t>(y, x);
            if (g < 0.35 * peak) continue;
            sw += g;
            sx += g * x;
            sy += g * y;
          }
        const double err = std::hypot(sx / sw - proj[i].x, sy / sw - proj[i].y);
        EXPECT_LT(err, 0.5) << m.name << " in " << name << " pose " << k;
        errors.push_back(err);
      }
    }
  }
  std::sort(errors.begin(), errors.end());
  ASSERT_GT(errors.size(), 500u);
  std::printf("marker dots checked: %zu; centroid error median %.3f px, p95 %.3f px, max %.3f px\n",
              errors.size(), errors[errors.size() / 2], errors[errors.size() * 95 / 100],
              errors.back());
  int seen_twice = 0;
  for (const auto& [name, n] : views_pose0)
    seen_twice += n >= 2;
  EXPECT_EQ(seen_twice, 72) << "every marker is seen by at least two cameras in pose 0";
}

TEST_F(SimClip, DepthMapsLieOnTheTruthSurface) {
  const TriangleMesh surface = readPly(dir_ / "truth/surface/pose_0001.ply");
  const RigCalibration rig = loadRig(dir_ / "rig.yaml");
  std::string header;
  std::vector<Eigen::Vector3d> markers;  // pose 1: depth on a marker film is not skin
  for (const auto& r : handscan::testing::csvRows(dir_ / "truth/markers.csv", &header))
    if (r[0] == "1") markers.emplace_back(std::stod(r[3]), std::stod(r[4]), std::stod(r[5]));
  int checked = 0;
  double worst = 0;
  for (const auto& cam : rig.cameras) {
    if (cam.role != CameraRole::kScanner) continue;
    const FloatImage d = readNpy(dir_ / "truth/depth/pose_0001" / (cam.name + ".npy"));
    for (int y = 0; y < d.rows; y += 37)
      for (int x = 0; x < d.cols; x += 41) {
        const float z = d.at(y, x);
        if (!std::isfinite(z)) continue;
        const Eigen::Vector3d ray_c = cam.R * cam.pixelRay(x, y);
        const Eigen::Vector3d p = cam.R.transpose() * (ray_c * (z / ray_c.z()) - cam.t);
        bool on_marker = false;
        for (const auto& m : markers)
          on_marker = on_marker || (m - p).norm() < 2.6;
        if (on_marker) continue;
        worst = std::max(worst, distanceToMesh(surface, p, 4.0));
        ++checked;
      }
  }
  EXPECT_GT(checked, 100);
  EXPECT_LT(worst, 0.01) << "mm from the truth surface";
}

TEST(SimClipOptions, RefusesToOverwriteAndNamesBadOptions) {
  const handscan::testing::TempDir tmp("handscan_exists");
  const fs::path& dir = tmp.path();
  std::ofstream(dir / "keep.txt") << "recorded";
  ClipOptions o;
  o.out = dir;
  o.poses = 1;
  try {
    generateClip(o);
    ADD_FAILURE() << "expected a refusal";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("--force"));
  }
  EXPECT_TRUE(fs::exists(dir / "keep.txt"));
  o.out = dir / "new";
  o.poses = 0;
  EXPECT_THROW(
      {
        try {
          generateClip(o);
        } catch (const std::invalid_argument& e) {
          EXPECT_THAT(e.what(), ::testing::HasSubstr("--poses: must be 1..100000, got 0"));
          throw;
        }
      },
      std::invalid_argument);
  EXPECT_FALSE(fs::exists(dir / "new"));
}

}  // namespace
}  // namespace handscan::sim
