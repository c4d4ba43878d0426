#include "processing/analysis/ppp.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "core/lens.h"

namespace handscan {

// The undistorted normalised rays of a camera on a step grid, computed once per camera.
struct CarverRayGrid {
  int step = 1, cols = 0, rows = 0;
  std::vector<Eigen::Vector2f> rays;
  CarverRayGrid(const PinholeModel& camera, int s) : step(s) {
    cols = (camera.width + s - 1) / s;
    rows = (camera.height + s - 1) / s;
    rays.resize(static_cast<size_t>(cols) * rows);
    tbb::parallel_for(0, rows, [&](int r) {
      for (int c = 0; c < cols; ++c)
        rays[static_cast<size_t>(r) * cols + c] = camera.normalised(c * s, r * s).cast<float>();
    });
  }
  const Eigen::Vector2f& at(int gc, int gr) const {
    return rays[static_cast<size_t>(gr) * cols + gc];
  }
};

namespace {

double segmentDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                       const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double s = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (p - (a + s * ab)).norm();
}

std::vector<ObservedPoint> observedPointsOnGrid(const CameraCalibration& camera,
                                                const FloatImage& depth,
                                                const CarverRayGrid& grid) {
  const int s = grid.step;
  const double f = camera.K(0, 0);
  auto z = [&](int gc, int gr) -> float {
    if (gc < 0 || gr < 0 || gc >= grid.cols || gr >= grid.rows)
      return std::numeric_limits<float>::quiet_NaN();
    return depth.at(gr * s, gc * s);
  };
  auto point = [&](int gc, int gr, float zz) {
    const Eigen::Vector2f& r = grid.at(gc, gr);
    return Eigen::Vector3f(r.x() * zz, r.y() * zz, zz);
  };
  const Eigen::Matrix3f Rt = camera.R.transpose().cast<float>();
  const Eigen::Vector3f t = camera.t.cast<float>();
  std::vector<ObservedPoint> out;
  for (int gr = 0; gr < grid.rows; ++gr)
    for (int gc = 0; gc < grid.cols; ++gc) {
      const float z0 = z(gc, gr);
      if (!std::isfinite(z0)) continue;
      const float zl = z(gc - 1, gr), zr = z(gc + 1, gr), zu = z(gc, gr - 1), zd = z(gc, gr + 1);
      if (!std::isfinite(zl) || !std::isfinite(zr) || !std::isfinite(zu) || !std::isfinite(zd))
        continue;
      const float jump = static_cast<float>(8.0 * z0 * s / f);
      if (std::abs(zl - z0) > jump || std::abs(zr - z0) > jump || std::abs(zu - z0) > jump ||
          std::abs(zd - z0) > jump)
        continue;
      const Eigen::Vector3f p = point(gc, gr, z0);
      Eigen::Vector3f n = (point(gc + 1, gr, zr) - point(gc - 1, gr, zl))
                              .cross(point(gc, gr + 1, zd) - point(gc, gr - 1, zu));
      if (n.squaredNorm() == 0) continue;
      n.normalize();
      if (n.dot(p) > 0) n = -n;  // towards the camera
      out.push_back({Rt * (p - t), Rt * n});
    }
  return out;
}

}  // namespace

double SegmentBones::distance(const Eigen::Vector3d& local) const {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& [a, b] : bones)
    d = std::min(d, segmentDistance(local, a, b));
  return d;
}

std::vector<SegmentBones> segmentBones(const HandModel& model,
                                       const std::vector<std::optional<Eigen::Isometry3d>>& ref) {
  const auto& segs = model.segments();
  std::vector<SegmentBones> out(segs.size());
  for (size_t k = 0; k < segs.size(); ++k) {
    const std::optional<Eigen::Isometry3d> self =
        ref.at(k) ? ref[k]
                  : (segs[k].has_reference ? std::optional(segs[k].reference) : std::nullopt);
    const std::vector<int> children = model.children(static_cast<int>(k));
    for (int c : children) {
      const std::optional<Eigen::Isometry3d> child =
          ref.at(c) ? ref[c]
                    : (segs[c].has_reference ? std::optional(segs[c].reference) : std::nullopt);
      if (self && child)
        out[k].bones.emplace_back(Eigen::Vector3d::Zero(), self->inverse() * child->translation());
    }
    if (out[k].bones.empty()) {
      // A tip (or no reference): along x past the furthest marker.
      double x = 0;
      for (const auto& m : segs[k].markers)
        x = std::max(x, m.position.x());
      out[k].bones.emplace_back(Eigen::Vector3d::Zero(), Eigen::Vector3d(x + 3, 0, 0));
    }
  }
  return out;
}

std::vector<ObservedPoint> observedPoints(const CameraCalibration& camera, const FloatImage& depth,
                                          int step) {
  return observedPointsOnGrid(camera, depth, CarverRayGrid(camera, step));
}

ShapeCarver::ShapeCarver(const RigCalibration& rig, const HandModel& model,
                         std::vector<SegmentBones> bones, CarveOptions options)
    : rig_(rig),
      model_(model),
      bones_(std::move(bones)),
      options_(options),
      segments_(model.segments().size()) {
  if (segments_.size() > 32)
    throw StudyError("hand model: " + std::to_string(segments_.size()) +
                     " segments (the carver assigns points to at most 32)");
  grids_.resize(rig.cameras.size());
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    if (rig.cameras[c].role == CameraRole::kScanner)
      grids_[c] = std::make_shared<const CarverRayGrid>(rig.cameras[c], options_.step_px);
}

ShapeCarver::~ShapeCarver() = default;

const CarverRayGrid& ShapeCarver::grid(int camera) const {
  if (!grids_.at(camera))
    throw StudyError("camera " + rig_.cameras.at(camera).name + " is not a scanner camera");
  return *grids_[camera];
}

void ShapeCarver::observe(int pose,
                          const std::vector<std::optional<Eigen::Isometry3d>>& world_from_segment,
                          const std::vector<StudyView>& views) {
  std::vector<std::vector<ObservedPoint>> per_view(views.size());
  tbb::parallel_for(size_t(0), views.size(), [&](size_t i) {
    const CameraCalibration& cam = rig_.cameras.at(views[i].camera);
    per_view[i] = observedPointsOnGrid(cam, views[i].depth, grid(views[i].camera));
  });
  const size_t ns = segments_.size();
  std::vector<Eigen::Isometry3d> seg_from_world(ns);
  for (size_t k = 0; k < ns; ++k)
    if (world_from_segment[k]) seg_from_world[k] = world_from_segment[k]->inverse();
  // 1. Each point's segments (in parallel): a bit per segment within the slack of the nearest.
  // The bones are placed in the world once (a distance does not change under a rigid motion).
  std::vector<SegmentBones> world_bones(ns);
  for (size_t k = 0; k < ns; ++k)
    if (world_from_segment[k])
      for (const auto& [a, b] : bones_[k].bones)
        world_bones[k].bones.emplace_back(*world_from_segment[k] * a, *world_from_segment[k] * b);
  std::vector<const ObservedPoint*> points;
  for (const auto& v : per_view)
    for (const ObservedPoint& o : v)
      points.push_back(&o);
  std::vector<uint32_t> assigned(points.size(), 0);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points.size(), 4096),
                    [&](const tbb::blocked_range<size_t>& r) {
                      std::vector<double> d(ns);
                      for (size_t i = r.begin(); i != r.end(); ++i) {
                        const Eigen::Vector3d x = points[i]->position.cast<double>();
                        double best = std::numeric_limits<double>::infinity();
                        for (size_t k = 0; k < ns; ++k) {
                          d[k] = world_from_segment[k] ? world_bones[k].distance(x)
                                                       : std::numeric_limits<double>::infinity();
                          best = std::min(best, d[k]);
                        }
                        if (!std::isfinite(best)) continue;
                        uint32_t bits = 0;
                        for (size_t k = 0; k < ns; ++k)
                          if (d[k] <= best + options_.assign_slack_mm) bits |= 1u << k;
                        assigned[i] = bits;
                      }
                    });
  std::vector<std::vector<uint32_t>> members(ns);
  for (size_t i = 0; i < points.size(); ++i)
    for (uint32_t bits = assigned[i]; bits; bits &= bits - 1)
      members[static_cast<size_t>(__builtin_ctz(bits))].push_back(static_cast<uint32_t>(i));
  // 2. Into each segment's cells, one task per segment (a map is touched by one task only).
  tbb::parallel_for(size_t(0), ns, [&](size_t k) {
    Segment& seg = segments_[k];
    const Eigen::Isometry3d& T = seg_from_world[k];
    for (uint32_t i : members[k]) {
      const Eigen::Vector3d local = T * points[i]->position.cast<double>();
      Cell& c = seg.cells[cellKey(local, options_.voxel_mm)];
      c.sum += local;
      c.normal += T.linear() * points[i]->normal.cast<double>();
      ++c.count;
      if (c.last_pose != pose) {
        c.last_pose = pose;
        if (c.poses < UINT16_MAX) ++c.poses;
      }
    }
    seg.observations += members[k].size();
  });
}

size_t ShapeCarver::candidates() {
  size_t n = 0;
  for (Segment& s : segments_) {
    // A fixed order (by cell key) so that a run is reproducible.
    std::vector<std::pair<uint64_t, const Cell*>> cells;
    cells.reserve(s.cells.size());
    for (const auto& [key, cell] : s.cells)
      if (cell.poses >= options_.min_support) cells.emplace_back(key, &cell);
    std::sort(cells.begin(), cells.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& kc : cells) {
      const Cell& c = *kc.second;
      s.points.push_back((c.sum / c.count).cast<float>());
      const Eigen::Vector3d nn = c.normal.norm() > 0 ? c.normal.normalized() : c.normal;
      s.normals.push_back(nn.cast<float>());
      s.support.push_back(c.poses);
    }
    s.votes.assign(s.points.size(), 0);
    s.cells.clear();
    s.cells.rehash(0);
    n += s.points.size();
  }
  return n;
}

void ShapeCarver::carve(const std::vector<std::optional<Eigen::Isometry3d>>& world_from_segment,
                        const std::vector<StudyView>& views) {
  const int w = std::max(1, options_.window_px);
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(w, w));
  for (const StudyView& v : views) {
    const CameraCalibration& cam = rig_.cameras.at(v.camera);
    // The nearest observed depth over the window; 0 where the window touches a pixel without
    // depth (never carves: a point must lie in front of a positive depth).
    cv::Mat depth(v.depth.rows, v.depth.cols, CV_32F, const_cast<float*>(v.depth.data.data()));
    cv::Mat filled = depth.clone();
    cv::patchNaNs(filled, 0);
    cv::Mat near;
    cv::erode(filled, near, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
    Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();
    cam_from_world.linear() = cam.R;
    cam_from_world.translation() = cam.t;
    const float fx = static_cast<float>(cam.K(0, 0)), fy = static_cast<float>(cam.K(1, 1));
    const float cx = static_cast<float>(cam.K(0, 2)), cy = static_cast<float>(cam.K(1, 2));
    const float sk = static_cast<float>(cam.K(0, 1));
    const auto lens = LensDistortion<float>::from(cam.dist);
    const float margin = static_cast<float>(options_.margin_mm);
    const uint16_t enough = static_cast<uint16_t>(std::min(options_.min_votes, int(UINT16_MAX)));
    for (size_t k = 0; k < segments_.size(); ++k) {
      if (!world_from_segment[k]) continue;
      Segment& s = segments_[k];
      const Eigen::Isometry3f T = (cam_from_world * *world_from_segment[k]).cast<float>();
      tbb::parallel_for(
          tbb::blocked_range<size_t>(0, s.points.size(), 4096),
          [&](const tbb::blocked_range<size_t>& r) {
            for (size_t i = r.begin(); i != r.end(); ++i) {
              if (s.votes[i] >= enough) continue;  // carved already
              const Eigen::Vector3f xc = T * s.points[i];
              if (xc.z() <= margin) continue;
              // The pinhole with OpenCV's distortion, in float (sub-millimetre, well below a
              // pixel at these depths).
              const float x = xc.x() / xc.z(), y = xc.y() / xc.z();
              float xd, yd;
              lens.apply(x, y, &xd, &yd);
              const float uf = fx * xd + sk * yd + cx, vf = fy * yd + cy;
              if (!(uf > -0.5f && vf > -0.5f && uf < near.cols - 0.5f && vf < near.rows - 0.5f))
                continue;
              const int u = static_cast<int>(uf + 0.5f), vv = static_cast<int>(vf + 0.5f);
              const float d = near.at<float>(vv, u);
              if (d > 0 && xc.z() < d - margin) ++s.votes[i];
            }
          });
    }
  }
}

std::vector<SegmentShape> ShapeCarver::shapes() const {
  std::vector<SegmentShape> out(segments_.size());
  for (size_t k = 0; k < segments_.size(); ++k) {
    const Segment& s = segments_[k];
    SegmentShape& o = out[k];
    o.name = model_.segments()[k].name;
    o.candidates = s.points.size();
    o.observations = s.observations;
    for (size_t i = 0; i < s.points.size(); ++i) {
      if (s.votes[i] >= options_.min_votes) {
        ++o.carved;
        continue;
      }
      o.points.push_back(s.points[i]);
      o.normals.push_back(s.normals[i]);
      o.support.push_back(s.support[i]);
    }
  }
  return out;
}

Eigen::Vector3i cellOf(const Eigen::Vector3d& p, double voxel) {
  return (p / voxel).array().floor().cast<int>();
}

uint64_t cellKey(const Eigen::Vector3i& cell) {
  auto q = [](int c) {
    const int64_t i = int64_t(c) + (int64_t(1) << 20);
    return static_cast<uint64_t>(std::clamp<int64_t>(i, 0, (int64_t(1) << 21) - 1));
  };
  return (q(cell.x()) << 42) | (q(cell.y()) << 21) | q(cell.z());
}

}  // namespace handscan
