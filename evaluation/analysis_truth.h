// The analysis against a simulated clip's truth (docs/analysis.md "Judged against the truth"):
//   * openTruthStudy: the study a perfect measurement would give — truth segment motions and
//     markers, and for every scanner view the truth depth where the projector lights the visible
//     skin (truth/depth masked by truth/lit), which is what the one-shot decoder can recover;
//   * scoreAgainstTruth: the measured deformation beside the truth `nonrigid_mm` of the skin at
//     each placed shape point (truth/surface/pose_NNNN.ply), per segment; and beside the truth's
//     one-sided deformation, which is what the smallest envelope measures: each point's true
//     displacement along the shape's normal (to the truth skin) minus its smallest over the
//     poses.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "processing/analysis/analysis.h"
#include "processing/analysis/study.h"

namespace handscan::sim {

// Throws StudyError naming the file when the clip has no truth depth maps or motions.
Study openTruthStudy(const std::filesystem::path& clip);

struct SegmentTruthScore {
  std::string segment;
  // Counted values (Analysis::counted) whose place has truth skin of this segment; the
  // correlation and the means are over these.
  size_t values = 0;
  // Where the truth skin is rigid (nonrigid_mm < 0.05): the P95 of the deformation over every
  // value of the paper's rule, over those facing their camera (boundary-nearest included:
  // rigid_*), and over the counted ones (rigid_*_no_boundary).
  size_t rigid_values_paper = 0, rigid_values = 0, rigid_values_no_boundary = 0;
  double rigid_p95_paper_mm = 0, rigid_p95_mm = 0, rigid_p95_no_boundary_mm = 0;
  double rigid_max_mm = 0;
  double correlation = 0;  // Pearson, measured deformation against truth nonrigid_mm
  double truth_mean_mm = 0, measured_mean_mm = 0;
  // The measurement itself: each counted value against the point's true distance (unsigned) to
  // the truth skin along its normal, Pearson's r and the mean |difference|; and the share of
  // those values where the truth skin lies inside the shape (the shape is then no envelope).
  size_t distance_values = 0;
  double distance_correlation = 0, distance_mae_mm = 0, skin_inside_share = 0;
  // The signed values (Analysis::signed_deformation) against the true signed distance.
  size_t signed_values = 0;
  double signed_correlation = 0, signed_mae_mm = 0;
  // Against the one-sided truth, over the poses where a point has both a counted value and
  // the truth skin, each side less its smallest over those poses (the measurement knows a point
  // only where it has values), and over the points whose one-sided truth exceeds
  // kOneSidedPointMm in one of them: the one-sided deformation's values, Pearson's r and the
  // mean |measured − truth|; and the same of the paper's deformation (unsigned, from the carved
  // shape).
  size_t one_sided_points = 0, one_sided_values = 0;
  double one_sided_correlation = 0, one_sided_mae_mm = 0;
  double one_sided_truth_mean_mm = 0, one_sided_measured_mean_mm = 0;
  double one_sided_paper_correlation = 0, one_sided_paper_mae_mm = 0;
};

// A point deforms (for the one-sided comparison) when its one-sided truth exceeds this in some
// pose.
inline constexpr double kOneSidedPointMm = 0.5;

// `clip` is the clip the analysis' study came from (directly, or through `handscan process`);
// `poses[j]` is the clip pose of the analysis' pose j. \context Uses oneTBB inside.
std::vector<SegmentTruthScore> scoreAgainstTruth(const Analysis& a, const Study& study,
                                                 const std::filesystem::path& clip,
                                                 const AnalysisProgress& progress = {});
nlohmann::json toJson(const std::vector<SegmentTruthScore>& scores);

}  // namespace handscan::sim
