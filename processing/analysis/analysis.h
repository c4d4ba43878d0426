// The whole analysis of a study (docs/analysis.md): segment shapes by PPP intersection, the
// non-rigid deformation of every shape point in every pose, the pose parameters, per-point
// statistics and how well the pose predicts the deformation (R²). The stages read the study pose
// by pose; `handscan analyze` writes the result with writeAnalysis().
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "processing/analysis/deformation.h"
#include "processing/analysis/pose_params.h"
#include "processing/analysis/ppp.h"
#include "processing/analysis/study.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan {

struct AnalysisOptions {
  CarveOptions carve;
  float radius_mm = 15;  // the paper's rule: no value without an observed triangle this near
  RangeMeshOptions mesh{2, 80, 1.0};  // the observed meshes (step 2 px)
  size_t first_pose = 0;              // deformation and pose parameters for [first_pose, end_pose)
  size_t end_pose = 0;                // 0: to the end
  std::optional<size_t> colour_pose;  // default: the middle of the range
  // The one-sided deformation's signed values averaged per pose over the shape points within
  // this radius (segment frame; 0: each point alone): the one-shot noise would otherwise enter
  // twice, in each value and in the smallest it is measured from. 2 mm: docs/analysis.md
  // ("Signed and one-sided") measures 0.5–3 mm.
  double one_sided_smoothing_mm = 2.0;
  int r2_folds = 5;
  size_t r2_max_points = 200;  // points per segment the R² is computed on (evenly spread)
};

// Progress of a stage: `done` of `total` poses. \context Called on the calling thread.
using AnalysisProgress = std::function<void(std::string_view stage, size_t done, size_t total)>;

struct PointStats {
  // Over the poses with a counted value (Analysis::counted; population variance).
  double mean_mm = 0, var_mm2 = 0;
  uint32_t count = 0;
  // Over the poses with a value counted with the boundary-nearest ones.
  double mean_with_boundary_mm = 0, var_with_boundary_mm2 = 0;
  uint32_t count_with_boundary = 0;
};

struct SegmentR2 {
  int segment = -1;
  std::vector<int> joints;  // joints (child segment indices) at either end of the segment
  size_t points = 0;        // points it was computed on
  size_t values = 0;
  std::optional<double> r2_cv;          // cross-validated R² of the pose model
  std::optional<double> r2_mean_share;  // share of variance a per-point mean explains
};

struct StageTime {
  std::string name;
  double seconds = 0;
};

struct Analysis {
  std::string source;
  std::vector<std::string> segment_names;
  std::vector<SegmentShape> shapes;  // per segment, segment frame
  std::vector<size_t> first_point;   // per segment: its first global point index
  size_t points = 0;
  std::vector<double> observed_share;  // per segment, see shapeCoverage()
  size_t first_pose = 0;
  std::vector<int64_t> seqs;  // per pose of the range
  float radius_mm = 15;
  // Points × poses (row-major), NaN / kNoValue where not computed.
  std::vector<float> deformation;
  std::vector<uint8_t> feature;
  // The same values signed: the nearest observed point's offset along the shape point's outward
  // normal (positive outside the shape). NaN where `deformation` is, and throughout when read
  // from an analysis written before it was kept.
  std::vector<float> signed_deformation;
  // The one-sided deformation (computeStatistics): each counted signed value less the point's
  // smallest counted signed value over the poses, which is the distance from the smallest
  // envelope of that point's observations; NaN where the value is not counted.
  std::vector<float> one_sided;
  std::vector<std::vector<JointPose>> joints;  // [pose of the range][joint], joint = child
  std::vector<PointStats> stats;
  std::vector<SegmentR2> r2;
  std::vector<StageTime> stages;
  size_t colour_pose = 0;  // index in the study

  size_t poses() const { return seqs.size(); }
  bool hasSigned() const { return !signed_deformation.empty(); }
  int segmentOf(size_t point) const;
  float value(size_t point, size_t pose) const { return deformation[point * poses() + pose]; }
  // A value the statistics count (docs/analysis.md): the paper's rule gave one, the point faces
  // the camera that observed its nearest triangle (kOppositeBit clear: not the far side of a
  // finger measured through it), and that nearest point is not on the observed mesh's boundary
  // (unless `with_boundary`).
  bool counted(size_t point, size_t pose, bool with_boundary = false) const {
    const size_t i = point * poses() + pose;
    const uint8_t skip = with_boundary ? kOppositeBit : (kOppositeBit | kBoundaryBit);
    return std::isfinite(deformation[i]) && !(feature[i] & skip);
  }
};

// Carves the shapes from every pose of the study. \context Uses oneTBB inside.
std::vector<SegmentShape> carveShapes(const Study& study, const CarveOptions& options,
                                      const AnalysisProgress& progress = {},
                                      std::vector<StageTime>* times = nullptr);

// The share of a shape's surface that some pose observed: the shape's points binned on a
// cylinder around its x axis (2 mm along it × 30° around it) between its extreme points; the
// share of bins with a point. A segment seen only from the back of the hand scores about ½.
double shapeCoverage(const SegmentShape& shape);

// The whole analysis; `shapes` from carveShapes() or an earlier run (--shapes).
Analysis analyze(const Study& study, std::vector<SegmentShape> shapes,
                 const AnalysisOptions& options, const AnalysisProgress& progress = {});

// The observed surface of one pose: its views' range meshes, fused.
FusedMesh observedMesh(const Study& study, const std::vector<StudyView>& views,
                       const RangeMeshOptions& options);

// Analysis::one_sided from the signed values (empty without them): per point and pose, the mean
// of the counted signed values of the shape points within `smoothing_mm` of it in that pose
// (itself among them), less the smallest such mean over the poses; NaN where the point's own
// value is not counted. \context Uses oneTBB inside.
std::vector<float> oneSidedDeformation(const Analysis& a, double smoothing_mm = 0);

// Statistics and R² from the deformation and joints (after analyze() or a merge), and the
// one-sided deformation.
void computeStatistics(Analysis& a, const HandModel& model, const AnalysisOptions& options);

// Writes DIR (docs/analysis.md "Outputs") through a partial folder (an existing DIR only with
// `force`), with `summary` as summary.json (analysisSummary() and what the caller adds).
void writeAnalysis(const Analysis& a, const Study& study, const std::filesystem::path& dir,
                   bool force, const nlohmann::json& summary);

// The same, with the colour pose placed by `colour` or (null) its PLY copied from `colour_from`.
void writeAnalysis(const Analysis& a, const HandModel& model, const StudyPose* colour,
                   const std::filesystem::path& colour_from, const std::filesystem::path& dir,
                   bool force, const nlohmann::json& summary);

// Reads what writeAnalysis wrote (statistics and R² are not read: computeStatistics()).
// Throws StudyError naming the file.
Analysis readAnalysis(const std::filesystem::path& dir, const HandModel& model);
// Joins folders of consecutive pose ranges with the same shapes (`handscan analyze merge`), in
// pose order; `dirs` name them in errors. Throws StudyError for gaps, overlaps or other shapes.
Analysis mergeAnalyses(std::vector<Analysis> parts, const std::vector<std::filesystem::path>& dirs);

// Reads the shapes an earlier run wrote (DIR/segments/<name>.ply), one per model segment, for
// --shapes. Throws StudyError naming the file.
std::vector<SegmentShape> readShapes(const std::filesystem::path& dir, const HandModel& model);

// summary.json's content without the truth block (docs/analysis.md).
nlohmann::json analysisSummary(const Analysis& a);

}  // namespace handscan
