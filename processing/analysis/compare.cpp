#include "processing/analysis/compare.h"

#include <tbb/parallel_for.h>

#include <cmath>
#include <limits>
#include <unordered_map>

namespace handscan {

namespace {

// Nearest neighbours among points by a uniform grid searched in growing shells.
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3f>& points, float cell) : points_(points), cell_(cell) {
    for (size_t i = 0; i < points.size(); ++i)
      cells_[key(index(points[i]))].push_back(i);
  }
  // The nearest point within `reach` (index, distance), or (-1, inf).
  std::pair<long, float> nearest(const Eigen::Vector3f& p, float reach) const {
    const Eigen::Vector3i c = index(p);
    long best = -1;
    float bd = std::numeric_limits<float>::infinity();
    const int shells = static_cast<int>(std::ceil(reach / cell_)) + 1;
    for (int r = 0; r <= shells; ++r) {
      // Points in shell r are at least (r - 1) cells away.
      if (best >= 0 && static_cast<float>(r - 1) * cell_ > bd) break;
      for (int x = -r; x <= r; ++x)
        for (int y = -r; y <= r; ++y)
          for (int z = -r; z <= r; ++z) {
            if (std::max({std::abs(x), std::abs(y), std::abs(z)}) != r) continue;
            const auto it = cells_.find(key(c + Eigen::Vector3i(x, y, z)));
            if (it == cells_.end()) continue;
            for (size_t i : it->second) {
              const float d = (points_[i] - p).norm();
              if (d < bd) bd = d, best = static_cast<long>(i);
            }
          }
    }
    if (bd > reach) return {-1, std::numeric_limits<float>::infinity()};
    return {best, bd};
  }

 private:
  Eigen::Vector3i index(const Eigen::Vector3f& p) const {
    return (p / cell_).array().floor().cast<int>();
  }
  static uint64_t key(const Eigen::Vector3i& i) {
    auto u = [](int v) {
      return static_cast<uint64_t>(static_cast<uint32_t>(v + (1 << 20))) & 0x1fffff;
    };
    return (u(i.x()) << 42) | (u(i.y()) << 21) | u(i.z());
  }
  const std::vector<Eigen::Vector3f>& points_;
  float cell_;
  std::unordered_map<uint64_t, std::vector<size_t>> cells_;
};

// Mean capped distance from `from` to `to`, and how many were beyond the cap.
std::pair<double, size_t> directed(const std::vector<Eigen::Vector3f>& from, const PointGrid& to,
                                   float cap, std::vector<long>* match = nullptr,
                                   float match_mm = 0) {
  std::vector<float> d(from.size());
  if (match) match->assign(from.size(), -1);
  tbb::parallel_for(size_t(0), from.size(), [&](size_t i) {
    const auto [j, dist] = to.nearest(from[i], cap);
    d[i] = j < 0 ? cap : dist;
    if (match && j >= 0 && dist <= match_mm) (*match)[i] = j;
  });
  double s = 0;
  size_t beyond = 0;
  for (float x : d)
    s += x, beyond += x >= cap;
  return {from.empty() ? 0.0 : s / static_cast<double>(from.size()), beyond};
}

}  // namespace

AnalysisComparison compareAnalyses(const Analysis& a, const Analysis& b, double match_mm,
                                   double cap_mm) {
  if (a.segment_names != b.segment_names) throw StudyError("compare: the hand models differ");
  if (a.seqs != b.seqs || a.first_pose != b.first_pose)
    throw StudyError("compare: the analyses cover different poses (" +
                     std::to_string(a.first_pose) + ":" + std::to_string(a.first_pose + a.poses()) +
                     " and " + std::to_string(b.first_pose) + ":" +
                     std::to_string(b.first_pose + b.poses()) + ")");
  AnalysisComparison out;
  const size_t n = a.poses();
  double chamfer_sum = 0, abs_sum = 0;
  size_t chamfer_points = 0;
  for (size_t k = 0; k < a.shapes.size(); ++k) {
    SegmentComparison c;
    c.segment = a.segment_names[k];
    const auto& pa = a.shapes[k].points;
    const auto& pb = b.shapes[k].points;
    c.points_a = pa.size();
    c.points_b = pb.size();
    if (!pa.empty() && !pb.empty()) {
      const PointGrid ga(pa, 1.0f), gb(pb, 1.0f);
      std::vector<long> match;
      std::tie(c.a_to_b_mm, c.beyond_cap_a) =
          directed(pa, gb, static_cast<float>(cap_mm), &match, static_cast<float>(match_mm));
      std::tie(c.b_to_a_mm, c.beyond_cap_b) = directed(pb, ga, static_cast<float>(cap_mm));
      c.chamfer_mm = (c.a_to_b_mm + c.b_to_a_mm) / 2;
      chamfer_sum += c.a_to_b_mm * static_cast<double>(pa.size()) +
                     c.b_to_a_mm * static_cast<double>(pb.size());
      chamfer_points += pa.size() + pb.size();
      double s = 0;
      for (size_t i = 0; i < pa.size(); ++i) {
        if (match[i] < 0) continue;
        ++c.pairs;
        const size_t ia = a.first_point[k] + i,
                     ib = b.first_point[k] + static_cast<size_t>(match[i]);
        for (size_t j = 0; j < n; ++j) {
          if (!a.counted(ia, j) || !b.counted(ib, j)) continue;
          const float va = a.deformation[ia * n + j], vb = b.deformation[ib * n + j];
          s += std::abs(va - vb);
          ++c.values;
        }
      }
      c.mae_mm = c.values ? s / static_cast<double>(c.values) : 0;
      abs_sum += s;
      out.values += c.values;
    }
    out.segments.push_back(c);
  }
  out.chamfer_mm = chamfer_points ? chamfer_sum / static_cast<double>(chamfer_points) : 0;
  out.mae_mm = out.values ? abs_sum / static_cast<double>(out.values) : 0;
  return out;
}

}  // namespace handscan
