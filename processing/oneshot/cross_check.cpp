#include "processing/oneshot/cross_check.h"

#include <cmath>
#include <unordered_map>

namespace handscan {
namespace {

struct CurveTally {
  int samples = 0, confirmed = 0, conflicts = 0;
};

}  // namespace

CrossCheckStats crossCheck(const std::vector<const StripeDecoder*>& decoders,
                           const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o) {
  CrossCheckStats stats;
  const size_t views = ranges.size();
  std::vector<std::unordered_map<int, CurveTally>> tally(views);
  const int step = std::max(1, o.step);
  for (size_t a = 0; a < views; ++a) {
    const RangeImage& ra = *ranges[a];
    if (ra.curve.empty()) continue;
    const PinholeModel& ca = decoders[a]->camera();
    const Eigen::Matrix3d Rt = ca.R.transpose();
    for (int y = step / 2; y < ra.height; y += step)
      for (int x = step / 2; x < ra.width; x += step) {
        const float z = ra.depth.at<float>(y, x);
        if (!std::isfinite(z)) continue;
        const int curve = ra.curve.at<uint16_t>(y, x) - 1;
        if (curve < 0) continue;
        const Eigen::Vector2f nx =
            decoders[a]->normalised(static_cast<float>(x), static_cast<float>(y));
        const Eigen::Vector3d X =
            Rt * (Eigen::Vector3d(nx.x(), nx.y(), 1) * static_cast<double>(z) - ca.t);
        bool confirmed = false;
        std::vector<std::pair<size_t, int>> contradicted;  // (view, curve) X lies in front of
        for (size_t b = 0; b < views; ++b) {
          if (b == a) continue;
          const RangeImage& rb = *ranges[b];
          if (rb.curve.empty()) continue;
          const PinholeModel& cb = decoders[b]->camera();
          const Eigen::Vector3d Xb = cb.toCamera(X);
          if (Xb.z() <= 0) continue;
          const auto p = cb.project(X);
          if (!p) continue;
          const int u = static_cast<int>(std::lround(p->x())),
                    v = static_cast<int>(std::lround(p->y()));
          if (u < 0 || v < 0 || u >= rb.width || v >= rb.height) continue;
          const float zb = rb.depth.at<float>(v, u);
          if (!std::isfinite(zb)) continue;
          if (std::abs(Xb.z() - zb) <= o.agree_mm) {
            confirmed = true;
          } else if (Xb.z() < zb - o.conflict_mm) {
            // X floats in front of what b sees along that ray: one of the two is wrong.
            contradicted.emplace_back(b, rb.curve.at<uint16_t>(v, u) - 1);
          }
        }
        CurveTally& t = tally[a][curve];
        ++t.samples;
        t.confirmed += confirmed;
        if (!contradicted.empty()) {
          if (!confirmed) ++t.conflicts;
          // A confirmed point in front of b's surface: b decoded that surface too far.
          // Unconfirmed, it is its word against b's: both count a conflict.
          for (const auto& [b, cb] : contradicted)
            if (cb >= 0) ++tally[b][cb].conflicts;
        }
      }
  }
  for (size_t a = 0; a < views; ++a) {
    RangeImage& ra = *ranges[a];
    bool changed = false;
    for (const auto& [curve, t] : tally[a]) {
      ++stats.curves;
      if (t.conflicts < 2 || t.conflicts < o.min_share * std::max(1, t.samples)) continue;
      ++stats.rejected;
      for (auto& c : ra.centres)
        if (c.curve == curve && c.label >= 0) c.label = -1, changed = true;
    }
    if (!changed) continue;
    const int before = cv::countNonZero(ra.confidence);
    decoders[a]->fill(&ra);
    stats.pixels_removed += static_cast<size_t>(before - cv::countNonZero(ra.confidence));
  }
  return stats;
}

}  // namespace handscan
