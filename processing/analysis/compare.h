// Two analyses of one study side by side (`handscan analyze compare A B`): the real pipeline
// against --from-truth on the same clip, or two settings of the method. Per segment:
//   * the shapes' Chamfer distance: the mean distance from each point of one shape to the nearest
//     point of the other, in both directions (segment frame), and their mean. A point farther
//     than `cap_mm` from the other shape counts as `cap_mm` (a part one shape has and the other
//     lacks) and is counted in `beyond_cap`;
//   * the deformation's mean absolute difference where both have a value: each point of A paired
//     with the nearest point of B's shape within `match_mm`, pose by pose.
#pragma once

#include <string>
#include <vector>

#include "processing/analysis/analysis.h"

namespace handscan {

struct SegmentComparison {
  std::string segment;
  size_t points_a = 0, points_b = 0;
  double a_to_b_mm = 0, b_to_a_mm = 0, chamfer_mm = 0;
  size_t beyond_cap_a = 0, beyond_cap_b = 0;
  size_t pairs = 0;   // points of A with a point of B within match_mm
  size_t values = 0;  // (pair, pose) where both have a value
  double mae_mm = 0;
};

struct AnalysisComparison {
  std::vector<SegmentComparison> segments;
  double chamfer_mm = 0;  // over all points (both directions, point-weighted)
  double mae_mm = 0;      // over all values
  size_t values = 0;
};

// Throws StudyError when the two cover different poses or segments. \context Uses oneTBB.
AnalysisComparison compareAnalyses(const Analysis& a, const Analysis& b, double match_mm = 1.0,
                                   double cap_mm = 10.0);

}  // namespace handscan
