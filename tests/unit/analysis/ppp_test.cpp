// PPP carving on a two-box scene: a static slab (segment "table") and a cube (segment "block")
// that moves over it from pose to pose, seen from above by four pinhole cameras. Every observed
// point is a candidate of both segments, so only carving can keep the cube out of the slab's
// shape: the cube's old places are seen through to the slab in the other poses.
#include "processing/analysis/ppp.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

namespace handscan {
namespace {

struct Box {
  Eigen::Vector3d lo, hi;
  // Ray–box intersection (slabs); the entry distance or +inf.
  double hit(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
    double t0 = 0, t1 = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      const double a = (lo[k] - o[k]) / d[k], b = (hi[k] - o[k]) / d[k];
      t0 = std::max(t0, std::min(a, b));
      t1 = std::min(t1, std::max(a, b));
    }
    return t0 <= t1 ? t0 : std::numeric_limits<double>::infinity();
  }
  double distance(const Eigen::Vector3d& p) const {  // to the surface, from outside or inside
    const Eigen::Vector3d q = p.cwiseMax(lo).cwiseMin(hi);
    if (q != p) return (p - q).norm();
    double d = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k)
      d = std::min({d, p[k] - lo[k], hi[k] - p[k]});
    return d;
  }
};

const Box kTable{{-60, -60, -10}, {60, 60, 0}};
Box block(const Eigen::Vector3d& at) {
  return {at + Eigen::Vector3d(-10, -10, 2), at + Eigen::Vector3d(10, 10, 22)};
}

RigCalibration fourCameras() {
  RigCalibration rig;
  const Eigen::Vector3d centres[4] = {
      {-150, -150, 400}, {150, -150, 400}, {-150, 150, 400}, {150, 150, 400}};
  for (int i = 0; i < 4; ++i) {
    CameraCalibration c;
    c.name = "cam_0" + std::to_string(i);
    c.role = CameraRole::kScanner;
    c.width = 320;
    c.height = 240;
    c.K << 400, 0, 159.5, 0, 400, 119.5, 0, 0, 1;
    // Looking at the origin, image y roughly along world -y.
    const Eigen::Vector3d z = (-centres[i]).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitX().cross(z).cross(z).normalized() * -1;
    const Eigen::Vector3d y = z.cross(x);
    c.R.row(0) = x.transpose();
    c.R.row(1) = y.transpose();
    c.R.row(2) = z.transpose();
    c.t = -c.R * centres[i];
    rig.cameras.push_back(c);
  }
  return rig;
}

FloatImage render(const CameraCalibration& cam, const std::vector<Box>& boxes) {
  FloatImage img;
  img.rows = cam.height;
  img.cols = cam.width;
  img.data.assign(static_cast<size_t>(img.rows) * img.cols, std::nanf(""));
  const Eigen::Vector3d o = cam.center();
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d d = cam.pixelRay(u, v);
      double t = std::numeric_limits<double>::infinity();
      for (const Box& b : boxes)
        t = std::min(t, b.hit(o, d));
      if (std::isfinite(t))
        img.data[static_cast<size_t>(v) * img.cols + u] =
            static_cast<float>(cam.toCamera(o + t * d).z());
    }
  return img;
}

HandModel twoSegments() {
  SegmentSpec table{"table", -1, {}, false, {}}, cube{"block", 0, {}, false, {}};
  for (const auto& p : {Eigen::Vector3d(-50, -50, 0), Eigen::Vector3d(50, -50, 0),
                        Eigen::Vector3d(-50, 50, 0), Eigen::Vector3d(50, 40, 0)})
    table.markers.push_back({"t", p});
  for (const auto& p : {Eigen::Vector3d(-8, -8, 22), Eigen::Vector3d(8, -8, 22),
                        Eigen::Vector3d(-8, 8, 22), Eigen::Vector3d(8, 6, 22)})
    cube.markers.push_back({"b", p});
  return HandModel({table, cube});
}

struct Scene {
  RigCalibration rig = fourCameras();
  HandModel model = twoSegments();
  // Each place twice: a cell must be observed in min_support (2) poses to be a candidate.
  std::vector<Eigen::Vector3d> block_at{{-30, -30, 0}, {-30, -30, 0}, {30, -30, 0}, {30, -30, 0},
                                        {-30, 30, 0},  {-30, 30, 0},  {30, 30, 0},  {30, 30, 0}};

  std::vector<std::optional<Eigen::Isometry3d>> motion(size_t pose) const {
    Eigen::Isometry3d b = Eigen::Isometry3d::Identity();
    b.translation() = block_at[pose];
    return {Eigen::Isometry3d::Identity(), b};
  }
  std::vector<StudyView> views(size_t pose) const {
    std::vector<StudyView> out;
    for (size_t c = 0; c < rig.cameras.size(); ++c)
      out.push_back({static_cast<int>(c), render(rig.cameras[c], {kTable, block(block_at[pose])})});
    return out;
  }

  std::vector<SegmentShape> carve(CarveOptions o) const {
    ShapeCarver carver(rig, model, segmentBones(model, motion(0)), o);
    std::vector<std::vector<StudyView>> v;
    for (size_t p = 0; p < block_at.size(); ++p)
      v.push_back(views(p));
    for (size_t p = 0; p < block_at.size(); ++p)
      carver.observe(static_cast<int>(p), motion(p), v[p]);
    carver.candidates();
    for (size_t p = 0; p < block_at.size(); ++p)
      carver.carve(motion(p), v[p]);
    return carver.shapes();
  }
};

size_t farFromTable(const SegmentShape& s, double mm) {
  return static_cast<size_t>(std::count_if(s.points.begin(), s.points.end(), [&](const auto& p) {
    return kTable.distance(p.template cast<double>()) > mm;
  }));
}

CarveOptions everywhere() {
  CarveOptions o;
  o.assign_slack_mm = 1e6;  // every observed point a candidate of both segments
  o.voxel_mm = 1.0;
  o.step_px = 1;
  return o;
}

TEST(PppCarving, TheMovingBlocksArtifactsVanishFromTheTablesShape) {
  const Scene scene;
  CarveOptions none = everywhere();
  none.min_votes = 1 << 15;  // nothing carved: the candidates as they are
  const SegmentShape before = scene.carve(none)[0];
  const SegmentShape after = scene.carve(everywhere())[0];
  // Without carving the block's faces sit in the table's frame: the test can fail.
  ASSERT_GT(farFromTable(before, 1.0), 500u);
  EXPECT_EQ(farFromTable(after, 1.0), 0u) << "of " << after.points.size() << " points";
  // And the table itself survives: its top face, 120×120 mm at 1 mm cells, mostly seen.
  size_t top = 0;
  for (const auto& p : after.points)
    top += std::abs(p.z()) < 0.6;
  EXPECT_GT(top, 8000u);
  EXPECT_GT(after.carved, 500u);
}

TEST(PppCarving, ASingleViewSeeingThroughDoesNotCarveWithTwoVotesNeeded) {
  // With one pose's view of the block's old place the votes decide: a point needs min_votes.
  Scene scene;
  scene.block_at = {{-30, -30, 0}, {30, 30, 0}};  // each place once: min_support 1 below
  CarveOptions o = everywhere();
  o.min_support = 1;
  o.min_votes = 1000;
  const SegmentShape kept = scene.carve(o)[0];
  o.min_votes = 1;
  const SegmentShape carved = scene.carve(o)[0];
  EXPECT_GT(farFromTable(kept, 1.0), farFromTable(carved, 1.0));
  EXPECT_LT(carved.points.size(), kept.points.size());
}

TEST(PppCarving, NormalsPointTowardsTheCameras) {
  const SegmentShape s = Scene().carve(everywhere())[0];
  size_t up = 0, top = 0;
  for (size_t i = 0; i < s.points.size(); ++i)
    if (std::abs(s.points[i].z()) < 0.6) ++top, up += s.normals[i].z() > 0.95f;
  ASSERT_GT(top, 0u);
  // All but the cells at the face's edges and the block's shadow borders.
  EXPECT_GT(static_cast<double>(up) / static_cast<double>(top), 0.95);
}

}  // namespace
}  // namespace handscan
