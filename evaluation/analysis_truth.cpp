#include "evaluation/analysis_truth.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "core/mesh.h"
#include "evaluation/clip_truth.h"
#include "processing/analysis/deformation.h"
#include "simulator/clip.h"

namespace handscan::sim {

namespace fs = std::filesystem;

Study openTruthStudy(const fs::path& clip) {
  for (const char* f :
       {"rig.yaml", "hand.yaml", "truth/segments.csv", "truth/markers.csv", "truth/depth"})
    if (!fs::exists(clip / f))
      throw StudyError((clip / f).string() + ": missing (--from-truth needs a simulated clip)");
  Study s;
  s.source = clip.string() + " (truth)";
  try {
    s.rig = loadRig(clip / "rig.yaml");
    s.model = HandModel::load(clip / "hand.yaml");
  } catch (const std::exception& e) {
    throw StudyError(e.what());
  }
  std::map<int64_t, StudyPose> poses;
  auto pose_of = [&](int64_t k) -> StudyPose* {
    auto it = poses.find(k);
    if (it == poses.end()) it = poses.emplace(k, blankPose(s.model, k)).first;
    return &it->second;
  };
  readSegmentMotions(CsvTable(clip / "truth" / "segments.csv"), "pose", s.model, pose_of);
  readSegmentMarkers(CsvTable(clip / "truth" / "markers.csv"), "pose", s.model, pose_of);
  for (auto& [k, p] : poses)
    s.poses.push_back(std::move(p));
  const std::vector<int> scanners = s.scannerCameras();
  std::vector<int64_t> seqs;
  for (const auto& p : s.poses)
    seqs.push_back(p.seq);
  s.load_views = [clip, scanners, rig = s.rig, seqs](size_t i) {
    std::vector<StudyView> views;
    for (int c : scanners) {
      const int pose = static_cast<int>(seqs.at(i));
      const fs::path dp = truthDepthPath(clip, pose, rig.cameras[c].name);
      const fs::path lp = truthLitPath(clip, pose, rig.cameras[c].name);
      if (!fs::exists(dp)) throw StudyError(dp.string() + ": missing");
      StudyView v;
      v.camera = c;
      try {
        v.depth = readNpy(dp);
      } catch (const std::exception& e) {
        throw StudyError(e.what());
      }
      // Only what the projector lights: what a perfect one-shot decoder recovers.
      const cv::Mat lit = cv::imread(lp.string(), cv::IMREAD_GRAYSCALE);
      if (lit.empty()) throw StudyError(lp.string() + ": missing or not an image");
      if (lit.rows != v.depth.rows || lit.cols != v.depth.cols)
        throw StudyError(lp.string() + ": size differs from " + dp.string());
      for (int y = 0; y < lit.rows; ++y)
        for (int x = 0; x < lit.cols; ++x)
          if (lit.at<uint8_t>(y, x) < 128)
            v.depth.data[static_cast<size_t>(y) * v.depth.cols + x] = std::nanf("");
      views.push_back(std::move(v));
    }
    return views;
  };
  return s;
}

namespace {

// Sums of (x, y) pairs (x measured, y truth): Pearson's r (0 with fewer than two pairs or
// without variance), the means and the mean |x − y| (0 without pairs).
struct PairSums {
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0, abs_diff = 0;
  size_t n = 0;
  void add(double x, double y) {
    sx += x, sy += y, sxx += x * x, syy += y * y, sxy += x * y, abs_diff += std::abs(x - y);
    ++n;
  }
  double correlation() const {
    if (n < 2) return 0;
    const double nn = static_cast<double>(n);
    const double cov = sxy / nn - (sx / nn) * (sy / nn);
    const double vx = sxx / nn - (sx / nn) * (sx / nn), vy = syy / nn - (sy / nn) * (sy / nn);
    return vx > 0 && vy > 0 ? cov / std::sqrt(vx * vy) : 0;
  }
  double meanX() const { return n ? sx / static_cast<double>(n) : 0; }
  double meanY() const { return n ? sy / static_cast<double>(n) : 0; }
  double meanAbsDiff() const { return n ? abs_diff / static_cast<double>(n) : 0; }
};

// How far from a placed shape point the truth skin is looked for: the skin's largest
// deformation and more; the nonrigid_mm comparison keeps to 2 mm as before.
constexpr float kOneSidedReachMm = 6.f, kNonrigidReachMm = 2.f;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t k = static_cast<size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace

std::vector<SegmentTruthScore> scoreAgainstTruth(const Analysis& a, const Study& study,
                                                 const fs::path& clip,
                                                 const AnalysisProgress& progress) {
  const size_t ns = a.shapes.size(), n = a.poses();
  struct Acc {
    std::vector<double> rigid_paper, rigid, rigid_nb;
    PairSums counted;  // measured against truth nonrigid_mm
  };
  std::vector<Acc> acc(ns);
  // Each point's signed distance along its normal to the truth skin, per pose (points × poses).
  std::vector<float> along(a.points * n, std::nanf(""));
  for (size_t j = 0; j < n; ++j) {
    const StudyPose& pose = study.poses.at(a.first_pose + j);
    const fs::path ply = truthSurfacePath(clip, static_cast<int>(pose.seq));
    std::vector<std::vector<float>> props;
    TriangleMesh mesh;
    try {
      mesh = readPly(ply, {"nonrigid_mm", "segment"}, &props);
    } catch (const std::exception& e) {
      throw StudyError(std::string(e.what()) +
                       " (the truth surface; generate without --no-surface)");
    }
    const ObservedSurface truth(mesh);
    const auto& tv = truth.mesh().vertices;
    const auto& tt = truth.mesh().triangles;
    for (size_t k = 0; k < ns; ++k) {
      if (!pose.world_from_segment[k]) continue;
      const Eigen::Isometry3f T = pose.world_from_segment[k]->cast<float>();
      const size_t np = a.shapes[k].points.size();
      std::vector<float> truth_mm(np, std::nanf(""));
      tbb::parallel_for(size_t(0), np, [&](size_t i) {
        const size_t p = a.first_point[k] + i;
        const Eigen::Vector3f x = T * a.shapes[k].points[i];
        const NearestObserved near = truth.nearest(x, kOneSidedReachMm);
        if (!near.found) return;
        const auto& t = tt[near.triangle];
        // Barycentric weights of the nearest point; the skin's segment is its nearest corner's.
        const Eigen::Vector3f e0 = tv[t[1]] - tv[t[0]], e1 = tv[t[2]] - tv[t[0]],
                              e2 = near.point - tv[t[0]];
        const float d00 = e0.dot(e0), d01 = e0.dot(e1), d11 = e1.dot(e1), d20 = e2.dot(e0),
                    d21 = e2.dot(e1), den = d00 * d11 - d01 * d01;
        if (den <= 0) return;
        const float wb = (d11 * d20 - d01 * d21) / den, wc = (d00 * d21 - d01 * d20) / den,
                    wa = 1 - wb - wc;
        const int corner = wa >= wb && wa >= wc ? t[0] : (wb >= wc ? t[1] : t[2]);
        if (static_cast<int>(props[1][corner]) != static_cast<int>(k)) return;
        along[p * n + j] = (near.point - x).dot(T.linear() * a.shapes[k].normals[i]);
        if (!std::isfinite(a.deformation[p * n + j]) || near.distance > kNonrigidReachMm) return;
        truth_mm[i] = wa * props[0][t[0]] + wb * props[0][t[1]] + wc * props[0][t[2]];
      });
      Acc& c = acc[k];
      for (size_t i = 0; i < np; ++i) {
        if (!std::isfinite(truth_mm[i])) continue;
        const size_t p = a.first_point[k] + i;
        const double m = a.deformation[p * n + j], t = truth_mm[i];
        if (t < 0.05) c.rigid_paper.push_back(m);
        if (!a.counted(p, j, true)) continue;
        if (t < 0.05) c.rigid.push_back(m);
        if (!a.counted(p, j)) continue;
        if (t < 0.05) c.rigid_nb.push_back(m);
        c.counted.add(m, t);
      }
    }
    if (progress) progress("truth", j + 1, n);
  }
  std::vector<SegmentTruthScore> out;
  for (size_t k = 0; k < ns; ++k) {
    const Acc& c = acc[k];
    SegmentTruthScore s;
    // The one-sided truth: each point's distance along its normal less its smallest. And the
    // measurement itself: each counted value against the point's true distance to the skin.
    PairSums one, one_paper, dist, sign;
    size_t inside = 0;
    for (size_t i = 0; i < a.shapes[k].points.size(); ++i) {
      const float* d = &along[(a.first_point[k] + i) * n];
      const size_t p = a.first_point[k] + i;
      // Over the poses both have: a counted value and the truth skin. The measurement knows the
      // point only where it has values, so both sides take their smallest over those poses.
      constexpr float kInf = std::numeric_limits<float>::infinity();
      float least = kInf, most = -kInf, least_measured = kInf;
      for (size_t j = 0; j < n; ++j) {
        if (!std::isfinite(d[j]) || !a.counted(p, j)) continue;
        least = std::min(least, d[j]), most = std::max(most, d[j]);
        if (!a.one_sided.empty()) least_measured = std::min(least_measured, a.one_sided[p * n + j]);
      }
      const bool deforms = most - least > kOneSidedPointMm;
      s.one_sided_points += deforms;
      for (size_t j = 0; j < n; ++j) {
        if (!std::isfinite(d[j]) || !a.counted(p, j)) continue;
        const double m = a.deformation[p * n + j];
        dist.add(m, std::abs(d[j]));
        inside += d[j] < 0;
        if (a.hasSigned()) sign.add(a.signed_deformation[p * n + j], d[j]);
        if (!deforms) continue;
        one_paper.add(m, d[j] - least);
        if (!a.one_sided.empty()) one.add(a.one_sided[p * n + j] - least_measured, d[j] - least);
      }
    }
    s.distance_values = dist.n;
    s.distance_correlation = dist.correlation();
    s.distance_mae_mm = dist.meanAbsDiff();
    s.skin_inside_share = dist.n ? static_cast<double>(inside) / static_cast<double>(dist.n) : 0;
    s.signed_values = sign.n;
    s.signed_correlation = sign.correlation();
    s.signed_mae_mm = sign.meanAbsDiff();
    s.one_sided_paper_correlation = one_paper.correlation();
    s.one_sided_paper_mae_mm = one_paper.meanAbsDiff();
    s.one_sided_values = one.n;
    s.one_sided_correlation = one.correlation();
    s.one_sided_mae_mm = one.meanAbsDiff();
    s.one_sided_measured_mean_mm = one.meanX();
    s.one_sided_truth_mean_mm = one.meanY();
    s.segment = a.shapes[k].name;
    s.values = c.counted.n;
    s.rigid_values = c.rigid.size();
    s.rigid_values_paper = c.rigid_paper.size();
    s.rigid_p95_paper_mm = percentile(c.rigid_paper, 0.95);
    s.rigid_values_no_boundary = c.rigid_nb.size();
    s.rigid_p95_mm = percentile(c.rigid, 0.95);
    s.rigid_p95_no_boundary_mm = percentile(c.rigid_nb, 0.95);
    s.rigid_max_mm = c.rigid.empty() ? 0 : *std::max_element(c.rigid.begin(), c.rigid.end());
    if (c.counted.n > 1) {
      s.correlation = c.counted.correlation();
      s.truth_mean_mm = c.counted.meanY();
      s.measured_mean_mm = c.counted.meanX();
    }
    out.push_back(s);
  }
  return out;
}

nlohmann::json toJson(const std::vector<SegmentTruthScore>& scores) {
  nlohmann::json segs = nlohmann::json::array();
  double worst = 0, worst_nb = 0, worst_paper = 0;
  for (const auto& s : scores) {
    segs.push_back({{"segment", s.segment},
                    {"values", s.values},
                    {"rigid_values", s.rigid_values},
                    {"rigid_p95_mm", s.rigid_p95_mm},
                    {"rigid_values_no_boundary", s.rigid_values_no_boundary},
                    {"rigid_p95_mm_no_boundary", s.rigid_p95_no_boundary_mm},
                    {"rigid_max_mm", s.rigid_max_mm},
                    {"rigid_values_paper_rule", s.rigid_values_paper},
                    {"rigid_p95_mm_paper_rule", s.rigid_p95_paper_mm},
                    {"correlation", s.correlation},
                    {"truth_mean_mm", s.truth_mean_mm},
                    {"measured_mean_mm", s.measured_mean_mm},
                    {"distance",
                     {{"values", s.distance_values},
                      {"correlation", s.distance_correlation},
                      {"mae_mm", s.distance_mae_mm},
                      {"skin_inside_share", s.skin_inside_share}}},
                    {"signed",
                     {{"values", s.signed_values},
                      {"correlation", s.signed_correlation},
                      {"mae_mm", s.signed_mae_mm}}},
                    {"one_sided",
                     {{"points", s.one_sided_points},
                      {"values", s.one_sided_values},
                      {"correlation", s.one_sided_correlation},
                      {"mae_mm", s.one_sided_mae_mm},
                      {"truth_mean_mm", s.one_sided_truth_mean_mm},
                      {"measured_mean_mm", s.one_sided_measured_mean_mm},
                      {"paper_correlation", s.one_sided_paper_correlation},
                      {"paper_mae_mm", s.one_sided_paper_mae_mm}}}});
    worst = std::max(worst, s.rigid_p95_mm);
    worst_paper = std::max(worst_paper, s.rigid_p95_paper_mm);
    worst_nb = std::max(worst_nb, s.rigid_p95_no_boundary_mm);
  }
  return {{"segments", segs},
          {"one_sided_point_mm", kOneSidedPointMm},
          {"rigid_p95_mm_worst_segment", worst},
          {"rigid_p95_mm_no_boundary_worst_segment", worst_nb},
          {"rigid_p95_mm_paper_rule_worst_segment", worst_paper}};
}

}  // namespace handscan::sim
