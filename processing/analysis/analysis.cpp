#include "processing/analysis/analysis.h"

#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/core.hpp>
#include <unordered_map>

namespace handscan {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void report(const AnalysisProgress& p, std::string_view stage, size_t done, size_t total) {
  if (p) p(stage, done, total);
}

}  // namespace

int Analysis::segmentOf(size_t point) const {
  const auto it = std::upper_bound(first_point.begin(), first_point.end(), point);
  return static_cast<int>(it - first_point.begin()) - 1;
}

std::vector<SegmentShape> carveShapes(const Study& study, const CarveOptions& options,
                                      const AnalysisProgress& progress,
                                      std::vector<StageTime>* times) {
  if (study.poses.empty()) throw StudyError(study.source + ": no poses");
  ShapeCarver carver(study.rig, study.model,
                     segmentBones(study.model, study.poses[0].world_from_segment), options);
  const size_t n = study.poses.size();
  double read_s = 0, observe_s = 0, carve_s = 0;
  for (size_t i = 0; i < n; ++i) {
    auto t = Clock::now();
    const std::vector<StudyView> views = study.load_views(i);
    read_s += since(t);
    t = Clock::now();
    carver.observe(static_cast<int>(i), study.poses[i].world_from_segment, views);
    observe_s += since(t);
    report(progress, "observe", i + 1, n);
  }
  auto t = Clock::now();
  carver.candidates();
  observe_s += since(t);
  for (size_t i = 0; i < n; ++i) {
    t = Clock::now();
    const std::vector<StudyView> views = study.load_views(i);
    read_s += since(t);
    t = Clock::now();
    carver.carve(study.poses[i].world_from_segment, views);
    carve_s += since(t);
    report(progress, "carve", i + 1, n);
  }
  if (times) {
    // A loop, not three push_backs of literals: those trip g++ 12's -Warray-bounds at -O3
    // (a false positive on the inlined copy of a short literal).
    const std::pair<const char*, double> stages[] = {
        {"shapes: reading the range images (twice)", read_s},
        {"shapes: register the observations", observe_s},
        {"shapes: carve by the pinhole pyramids", carve_s}};
    for (const auto& [name, seconds] : stages)
      times->push_back({name, seconds});
  }
  return carver.shapes();
}

double shapeCoverage(const SegmentShape& shape) {
  if (shape.points.size() < 3) return 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  float xmin = std::numeric_limits<float>::infinity(), xmax = -xmin;
  for (const auto& p : shape.points) {
    c += p.cast<double>();
    xmin = std::min(xmin, p.x());
    xmax = std::max(xmax, p.x());
  }
  c /= static_cast<double>(shape.points.size());
  constexpr double kAxial = 2.0;
  constexpr int kAround = 12;
  const int na = std::max(1, static_cast<int>(std::ceil((xmax - xmin) / kAxial)));
  std::vector<uint8_t> hit(static_cast<size_t>(na) * kAround, 0);
  for (const auto& p : shape.points) {
    const int a = std::min(na - 1, static_cast<int>((p.x() - xmin) / kAxial));
    const double ang = std::atan2(p.z() - c.z(), p.y() - c.y()) + M_PI;
    const int r = std::min(kAround - 1, static_cast<int>(ang / (2 * M_PI) * kAround));
    hit[static_cast<size_t>(a) * kAround + r] = 1;
  }
  return std::accumulate(hit.begin(), hit.end(), 0.0) / static_cast<double>(hit.size());
}

FusedMesh observedMesh(const Study& study, const std::vector<StudyView>& views,
                       const RangeMeshOptions& options) {
  std::vector<RangeImage> ranges(views.size());
  std::vector<CameraMesh> meshes(views.size());
  tbb::parallel_for(size_t(0), views.size(), [&](size_t i) {
    const StudyView& v = views[i];
    RangeImage& r = ranges[i];
    r.width = v.depth.cols;
    r.height = v.depth.rows;
    r.depth = cv::Mat(v.depth.rows, v.depth.cols, CV_32F);
    std::copy(v.depth.data.begin(), v.depth.data.end(), r.depth.ptr<float>());
    r.confidence = cv::Mat(v.depth.rows, v.depth.cols, CV_8U);
    for (int y = 0; y < r.height; ++y)
      for (int x = 0; x < r.width; ++x)
        r.confidence.at<uint8_t>(y, x) = std::isfinite(r.depth.at<float>(y, x)) ? 255 : 0;
    meshes[i] = meshRangeImage(r, study.rig.cameras[v.camera], v.camera, options);
  });
  std::vector<const RangeImage*> rp;
  for (const auto& r : ranges)
    rp.push_back(&r);
  return fuseMeshes(meshes, rp, study.rig.cameras, options);
}

Analysis analyze(const Study& study, std::vector<SegmentShape> shapes,
                 const AnalysisOptions& options, const AnalysisProgress& progress) {
  const auto& segs = study.model.segments();
  if (shapes.size() != segs.size())
    throw StudyError("shapes: " + std::to_string(shapes.size()) + " segments (the hand model has " +
                     std::to_string(segs.size()) + ")");
  const size_t first = options.first_pose;
  const size_t end = options.end_pose == 0 ? study.poses.size() : options.end_pose;
  if (first >= end || end > study.poses.size())
    throw StudyError("--poses: " + std::to_string(first) + ":" + std::to_string(end) +
                     " is not a range of the study's " + std::to_string(study.poses.size()) +
                     " poses (0:" + std::to_string(study.poses.size()) + ")");
  Analysis a;
  a.source = study.source;
  a.radius_mm = options.radius_mm;
  a.first_pose = first;
  for (const auto& s : segs)
    a.segment_names.push_back(s.name);
  a.shapes = std::move(shapes);
  for (const auto& s : a.shapes) {
    a.first_point.push_back(a.points);
    a.points += s.points.size();
    a.observed_share.push_back(shapeCoverage(s));
  }
  const size_t n = end - first;
  for (size_t i = first; i < end; ++i)
    a.seqs.push_back(study.poses[i].seq);
  a.colour_pose = options.colour_pose.value_or(first + n / 2);
  if (a.colour_pose < first || a.colour_pose >= end)
    throw StudyError("--pose: " + std::to_string(a.colour_pose) + " is outside the range " +
                     std::to_string(first) + ":" + std::to_string(end));
  a.deformation.assign(a.points * n, std::numeric_limits<float>::quiet_NaN());
  a.signed_deformation.assign(a.points * n, std::numeric_limits<float>::quiet_NaN());
  a.feature.assign(a.points * n, kNoValue);

  double read_s = 0, mesh_s = 0, bvh_s = 0, query_s = 0;
  std::vector<Eigen::Vector3f> placed, placed_normals, viewpoints;
  std::vector<float> dist, along;
  std::vector<uint8_t> feat;
  for (size_t j = 0; j < n; ++j) {
    const StudyPose& pose = study.poses[first + j];
    auto tm = Clock::now();
    const std::vector<StudyView> views = study.load_views(first + j);
    read_s += since(tm);
    tm = Clock::now();
    FusedMesh fused = observedMesh(study, views, options.mesh);
    // Where each triangle was seen from: its camera's centre.
    viewpoints.clear();
    for (const auto& t : fused.mesh.triangles)
      viewpoints.push_back(study.rig.cameras.at(fused.camera.at(t[0])).center().cast<float>());
    mesh_s += since(tm);
    tm = Clock::now();
    const ObservedSurface surface(std::move(fused.mesh));
    bvh_s += since(tm);
    tm = Clock::now();
    for (size_t k = 0; k < segs.size(); ++k) {
      if (!pose.world_from_segment[k] || a.shapes[k].points.empty()) continue;
      const Eigen::Isometry3f T = pose.world_from_segment[k]->cast<float>();
      placed.clear();
      placed_normals.clear();
      for (const auto& p : a.shapes[k].points)
        placed.push_back(T * p);
      for (const auto& q : a.shapes[k].normals)
        placed_normals.push_back(T.linear() * q);
      dist.resize(placed.size());
      along.resize(placed.size());
      feat.resize(placed.size());
      measureDeformation(surface, placed, &placed_normals, &viewpoints, options.radius_mm,
                         dist.data(), feat.data(), along.data());
      for (size_t i = 0; i < placed.size(); ++i) {
        const size_t v = (a.first_point[k] + i) * n + j;
        a.deformation[v] = dist[i];
        a.signed_deformation[v] = along[i];
        a.feature[v] = feat[i];
      }
    }
    query_s += since(tm);
    a.joints.push_back(poseParameters(study.model, study.poses[0].markers, pose.markers));
    report(progress, "deformation", j + 1, n);
  }
  a.stages.push_back({"deformation: reading the range images", read_s});
  a.stages.push_back({"deformation: observed meshes", mesh_s});
  a.stages.push_back({"deformation: BVH builds", bvh_s});
  a.stages.push_back({"deformation: nearest triangles (15 mm rule)", query_s});
  const auto ts = Clock::now();
  computeStatistics(a, study.model, options);
  a.stages.push_back({"statistics and R²", since(ts)});
  return a;
}

namespace {

// Cross-validated ridge regression of one point's values on the pose features, and of the
// per-point mean (the same folds): sums of squared errors.
struct FoldErrors {
  double sse_model = 0, sse_mean = 0;
};

FoldErrors crossValidate(const Eigen::MatrixXd& X, const Eigen::VectorXd& y, int folds) {
  FoldErrors e;
  const Eigen::Index n = X.rows(), d = X.cols();
  for (int f = 0; f < folds; ++f) {
    // Contiguous blocks of poses: neighbouring poses of a recording are alike, so a random split
    // would flatter the model.
    const Eigen::Index lo = n * f / folds, hi = n * (f + 1) / folds;
    const Eigen::Index nt = n - (hi - lo);
    if (hi == lo || nt < 2) continue;
    Eigen::MatrixXd Xt(nt, d);
    Eigen::VectorXd yt(nt);
    for (Eigen::Index i = 0, r = 0; i < n; ++i)
      if (i < lo || i >= hi) Xt.row(r) = X.row(i), yt(r++) = y(i);
    const Eigen::RowVectorXd mu = Xt.colwise().mean();
    Eigen::RowVectorXd sd = ((Xt.rowwise() - mu).array().square().colwise().mean()).sqrt();
    for (Eigen::Index c = 0; c < d; ++c)
      if (sd(c) < 1e-12) sd(c) = 1;  // a constant feature carries nothing
    const Eigen::MatrixXd Z = (Xt.rowwise() - mu).array().rowwise() / sd.array();
    const double ym = yt.mean();
    constexpr double kRidge = 1.0;  // on standardised features
    const Eigen::MatrixXd A = Z.transpose() * Z + kRidge * Eigen::MatrixXd::Identity(d, d);
    const Eigen::VectorXd w = A.ldlt().solve(Z.transpose() * (yt.array() - ym).matrix());
    for (Eigen::Index i = lo; i < hi; ++i) {
      const Eigen::RowVectorXd z = (X.row(i) - mu).array() / sd.array();
      const double pred = ym + z.dot(w);
      e.sse_model += (y(i) - pred) * (y(i) - pred);
      e.sse_mean += (y(i) - ym) * (y(i) - ym);
    }
  }
  return e;
}

}  // namespace

namespace {

// Per point of `shape`, the indices of its points within `radius` (itself included), from a
// grid of `radius` cells (ppp.h's cellKey: exact, so no cell is visited twice).
std::vector<std::vector<uint32_t>> neighbours(const SegmentShape& shape, double radius) {
  const size_t np = shape.points.size();
  std::vector<std::vector<uint32_t>> out(np);
  if (radius <= 0) {
    for (size_t i = 0; i < np; ++i)
      out[i] = {static_cast<uint32_t>(i)};
    return out;
  }
  auto cell = [&](const Eigen::Vector3f& p) { return cellOf(p.cast<double>(), radius); };
  std::unordered_map<uint64_t, std::vector<uint32_t>> grid;
  for (size_t i = 0; i < np; ++i)
    grid[cellKey(cell(shape.points[i]))].push_back(static_cast<uint32_t>(i));
  const float r2 = static_cast<float>(radius * radius);
  tbb::parallel_for(size_t(0), np, [&](size_t i) {
    const Eigen::Vector3i c = cell(shape.points[i]);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(cellKey(Eigen::Vector3i(c + Eigen::Vector3i(dx, dy, dz))));
          if (it == grid.end()) continue;
          for (uint32_t q : it->second)
            if ((shape.points[q] - shape.points[i]).squaredNorm() <= r2) out[i].push_back(q);
        }
  });
  return out;
}

}  // namespace

std::vector<float> oneSidedDeformation(const Analysis& a, double smoothing_mm) {
  if (!a.hasSigned()) return {};
  const size_t n = a.poses();
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  std::vector<float> out(a.points * n, kNaN);
  for (size_t k = 0; k < a.shapes.size(); ++k) {
    const size_t first = a.first_point[k];
    const auto near = neighbours(a.shapes[k], smoothing_mm);
    tbb::parallel_for(size_t(0), near.size(), [&](size_t i) {
      const size_t p = first + i;
      float least = std::numeric_limits<float>::infinity();
      for (size_t j = 0; j < n; ++j) {
        if (!a.counted(p, j)) continue;
        double sum = 0;
        int count = 0;
        for (uint32_t q : near[i])
          if (a.counted(first + q, j)) sum += a.signed_deformation[(first + q) * n + j], ++count;
        const float mean = static_cast<float>(sum / count);  // count ≥ 1: the point itself
        out[p * n + j] = mean;
        least = std::min(least, mean);
      }
      for (size_t j = 0; j < n; ++j)
        out[p * n + j] -= least;  // NaN stays NaN
    });
  }
  return out;
}

void computeStatistics(Analysis& a, const HandModel& model, const AnalysisOptions& options) {
  const size_t n = a.poses();
  a.stats.assign(a.points, {});
  a.one_sided = oneSidedDeformation(a, options.one_sided_smoothing_mm);
  tbb::parallel_for(size_t(0), a.points, [&](size_t p) {
    PointStats& s = a.stats[p];
    double sum = 0, sum2 = 0, sum_b = 0, sum2_b = 0;
    for (size_t j = 0; j < n; ++j) {
      if (!a.counted(p, j, true)) continue;
      const double v = a.deformation[p * n + j];
      ++s.count_with_boundary;
      sum_b += v;
      sum2_b += v * v;
      if (!a.counted(p, j)) continue;
      ++s.count;
      sum += v;
      sum2 += v * v;
    }
    if (s.count) {
      s.mean_mm = sum / s.count;
      s.var_mm2 = std::max(0.0, sum2 / s.count - s.mean_mm * s.mean_mm);
    }
    if (s.count_with_boundary) {
      s.mean_with_boundary_mm = sum_b / s.count_with_boundary;
      s.var_with_boundary_mm2 = std::max(
          0.0, sum2_b / s.count_with_boundary - s.mean_with_boundary_mm * s.mean_with_boundary_mm);
    }
  });

  // R² of the pose model, per segment.
  const auto& segs = model.segments();
  std::map<int, size_t> joint_index;  // child segment → index in a pose's JointPose vector
  if (!a.joints.empty())
    for (size_t i = 0; i < a.joints[0].size(); ++i)
      joint_index[a.joints[0][i].child] = i;
  a.r2.clear();
  for (size_t k = 0; k < segs.size(); ++k) {
    SegmentR2 r;
    r.segment = static_cast<int>(k);
    if (segs[k].parent >= 0) r.joints.push_back(static_cast<int>(k));
    for (int c : model.children(static_cast<int>(k)))
      r.joints.push_back(c);
    // The poses where every joint at either end has a value; features: q's vector part and t of
    // each joint (qw follows from them), and their squares (flexion acts on both sides of zero).
    std::vector<size_t> poses;
    for (size_t j = 0; j < n && !r.joints.empty(); ++j) {
      bool ok = true;
      for (int c : r.joints)
        ok = ok && a.joints[j][joint_index.at(c)].valid;
      if (ok) poses.push_back(j);
    }
    const size_t d = r.joints.size() * 12;
    Eigen::MatrixXd X(static_cast<Eigen::Index>(poses.size()), static_cast<Eigen::Index>(d));
    for (size_t i = 0; i < poses.size(); ++i)
      for (size_t q = 0; q < r.joints.size(); ++q) {
        const JointPose& jp = a.joints[poses[i]][joint_index.at(r.joints[q])];
        const double f[6] = {jp.q.x(), jp.q.y(), jp.q.z(), jp.t.x(), jp.t.y(), jp.t.z()};
        for (int c = 0; c < 6; ++c) {
          X(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(q * 12 + c)) = f[c];
          X(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(q * 12 + 6 + c)) = f[c] * f[c];
        }
      }
    // The points: evenly spread over the segment's points with values in enough poses.
    std::vector<size_t> candidates;
    const size_t lo = a.first_point[k], hi = lo + a.shapes[k].points.size();
    for (size_t p = lo; p < hi; ++p)
      if (a.stats[p].count >= static_cast<uint32_t>(4 * options.r2_folds)) candidates.push_back(p);
    std::vector<size_t> chosen;
    const size_t m = std::min(options.r2_max_points, candidates.size());
    for (size_t i = 0; i < m; ++i)
      chosen.push_back(candidates[i * candidates.size() / m]);
    // Sums over the chosen points: errors of both models, and the spread about the segment's mean.
    std::vector<FoldErrors> errs(chosen.size());
    std::vector<double> sum(chosen.size()), sum2(chosen.size());
    std::vector<size_t> cnt(chosen.size());
    if (!poses.empty())
      tbb::parallel_for(size_t(0), chosen.size(), [&](size_t c) {
        std::vector<Eigen::Index> rows;
        for (size_t i = 0; i < poses.size(); ++i)
          if (a.counted(chosen[c], poses[i])) rows.push_back(static_cast<Eigen::Index>(i));
        if (rows.size() < static_cast<size_t>(2 * options.r2_folds)) return;
        Eigen::MatrixXd Xp(static_cast<Eigen::Index>(rows.size()), X.cols());
        Eigen::VectorXd y(static_cast<Eigen::Index>(rows.size()));
        for (size_t i = 0; i < rows.size(); ++i) {
          Xp.row(static_cast<Eigen::Index>(i)) = X.row(rows[i]);
          y(static_cast<Eigen::Index>(i)) = a.deformation[chosen[c] * n + poses[rows[i]]];
        }
        errs[c] = crossValidate(Xp, y, options.r2_folds);
        sum[c] = y.sum();
        sum2[c] = y.squaredNorm();
        cnt[c] = rows.size();
      });
    double sse = 0, sse_mean = 0, s = 0, s2 = 0;
    size_t total = 0;
    for (size_t c = 0; c < chosen.size(); ++c) {
      if (!cnt[c]) continue;
      ++r.points;
      sse += errs[c].sse_model;
      sse_mean += errs[c].sse_mean;
      s += sum[c];
      s2 += sum2[c];
      total += cnt[c];
    }
    r.values = total;
    if (total > 1) {
      const double sst = s2 - s * s / static_cast<double>(total);
      if (sst > 1e-12) {
        r.r2_cv = 1 - sse / sst;
        r.r2_mean_share = 1 - sse_mean / sst;
      }
    }
    a.r2.push_back(r);
  }
}

}  // namespace handscan
