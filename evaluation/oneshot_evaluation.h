// The one-shot decoder over a recording's scanner cameras, set after set, as `handscan process`
// runs it: range images (range/set_NNNNNN/<camera>.npy), meshes (meshes/set_NNNNNN/<camera>.ply
// and fused.ply) and, against a clip's truth depth maps and lit masks (clip_truth.h), the RMS
// error over decoded pixels, the share of projector-lit, camera-visible pixels decoded, and the
// share of decoded pixels more than 2 mm off (wrong stripe labels).
#pragma once

#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/calibration.h"
#include "core/mesh.h"
#include "evaluation/truth_surface.h"
#include "processing/oneshot/decode.h"
#include "processing/oneshot/pattern/stripe_pattern.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan::sim {

struct OneshotTruthSummary {
  double depth_rms_mm = 0;
  double lit_visible_decoded = 0;      // share of lit, visible truth pixels decoded
  double decoded_off_surface_2mm = 0;  // share of decoded points > 2 mm from the truth surface
  double decoded_off_depth_2mm = 0;    // share with depth > 2 mm from the truth depth there
  double decoded_wrong_stripe = 0;     // share in another stripe than the truth's point there
  // The fused mesh against the truth's skin (truth/surface/, when the clip has it): of the skin's
  // vertices some decoded scanner view sees lit, the share within 1 mm of the fused mesh; and
  // of all the skin's vertices.
  double fused_complete = NAN;
  double fused_skin_share = NAN;
  size_t fused_seen_vertices = 0;
};

struct OneshotSummary {
  int views = 0;
  int sets = 0;
  double cross_check_ms_per_set = 0;
  int curves_rejected = 0, curves_labelled_by_other_views = 0;
  size_t pixels_removed_by_cross_check = 0;
  double decode_ms_per_view = 0, decoder_setup_ms_per_camera = 0;
  size_t fused_triangles = 0;
  bool with_truth = false;
  OneshotTruthSummary truth;
};

// \context Not thread-safe (one stream of sets).
class OneshotEvaluation {
 public:
  // Writes under `out`; `truth_clip` empty, or a clip whose truth depth maps are compared with.
  OneshotEvaluation(const RigCalibration& rig, std::filesystem::path out,
                    std::filesystem::path truth_clip, int mesh_step);

  // Decodes one camera's image of the set (non-scanner cameras and empty images are skipped).
  void add(size_t camera, const cv::Mat& image);
  // After the set's last camera: the cross-check between its views, then range images, meshes,
  // the fused mesh and, when there is a truth, the comparison with pose `truth_pose`.
  void finishSet(uint64_t seq, int truth_pose);
  OneshotSummary summary() const;

 private:
  void compare(int pose, size_t camera, const CameraCalibration& cam, const RangeImage& r);
  // The fused mesh's completeness against pose `pose`'s truth skin, seen through set_truth_.
  void completeness(int pose, const TriangleMesh& fused);

  const RigCalibration& rig_;
  std::filesystem::path out_, truth_clip_;
  const StripePattern pattern_;
  std::map<size_t, std::unique_ptr<StripeDecoder>> decoders_;  // per scanner camera
  RangeMeshOptions mesh_options_;
  std::vector<RangeImage> ranges_;  // this set's, decoded (the first cams_.size())
  std::vector<size_t> cams_;        // their cameras
  size_t fused_triangles_ = 0;
  double check_ms_ = 0;
  int sets_ = 0, rejected_ = 0, transferred_ = 0;
  size_t carved_ = 0;
  static constexpr double kOffMm = 2;
  std::map<size_t, std::unique_ptr<PixelRays>> rays_;  // per scanner camera, for the truth
  size_t lit_visible_ = 0, decoded_in_ = 0, decoded_ = 0, compared_ = 0;
  struct ViewTruth {  // this set's views with a truth: for the fused mesh's completeness
    size_t camera;
    FloatImage depth;
    cv::Mat lit;
  };
  std::vector<ViewTruth> set_truth_;
  size_t skin_vertices_ = 0, seen_ = 0, seen_covered_ = 0, covered_ = 0;
  static constexpr double kCoveredMm = 1;
  size_t off_ = 0;        // decoded points more than 2 mm from the truth surface
  size_t depth_off_ = 0;  // decoded pixels whose depth is more than 2 mm from the truth depth
  size_t with_truth_ = 0, wrong_label_ = 0;  // decoded where the truth sees the hand; of them,
                                             // in another stripe than the truth's point there
  double sum2_ = 0, ms_ = 0, setup_ms_ = 0;
  int views_ = 0;
};

}  // namespace handscan::sim
