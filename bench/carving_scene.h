// A synthetic input for PPP carving (processing/analysis/ppp.h) at the paper's scale, for its
// benchmark (tests/bench/analysis_bench.cpp): the simulated rig (makeRig: 39 cameras, of which
// the 10 scanners at 1600 × 1200, f ≈ 2667 px, 520 mm from the volume centre), the simulator's
// skinned hand (18 segments, its non-rigid deformation included) moved by a motion script, and
// per pose and scanner camera the truth depth where the projector lights the visible skin — what
// `openTruthStudy` reads from a clip, rendered here in memory (Embree) with `range_noise_mm` of
// Gaussian noise on z, like a decoder's.
//
// Rendering is not what the benchmark measures: a bank of `bank_poses` distinct poses is
// rendered once, and a study of any length cycles through it (pose p is bank pose p % bank). The
// depth maps are kept cropped to their valid pixels (a full bank would take 1.8 GB) and written
// into full-size, reused views on demand.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/hand_model.h"
#include "processing/analysis/study.h"
#include "simulator/rig_layout.h"

namespace handscan::bench {

struct CarvingSceneOptions {
  int bank_poses = 24;            // distinct poses rendered, evenly spread over the script
  std::string motion = "survey";  // scriptedPose's; survey shows every side of the hand
  int detail = 2;                 // skin mesh resolution (voxelForDetail: 1 mm)
  double range_noise_mm = 0.1;    // Gaussian, on z, per pixel
  uint64_t seed = 1;              // motion and noise
  sim::RigOptions rig;            // the default: 39 cameras, 10 scanners
};

// Full-size views of the rig's scanner cameras, reused from pose to pose; `written` is each
// view's rectangle holding depth (x0, y0, x1, y1; empty when x1 <= x0).
struct CarvingViews {
  std::vector<StudyView> views;
  std::vector<std::array<int, 4>> written;
};

// Immutable after construction; load() may be called from one thread at a time per `out`.
class CarvingScene {
 public:
  // Builds the skin and renders the bank (seconds to minutes; uses every core).
  explicit CarvingScene(const CarvingSceneOptions& options = {});

  const CarvingSceneOptions& options() const { return options_; }
  const RigCalibration& rig() const { return rig_; }
  const HandModel& model() const { return model_; }
  int bankPoses() const { return static_cast<int>(motions_.size()); }
  // World ← segment of study pose `pose` (every segment known).
  const std::vector<std::optional<Eigen::Isometry3d>>& motions(int pose) const;
  // Writes study pose `pose`'s depth maps into `out` (sized on first use), NaN elsewhere.
  void load(int pose, CarvingViews& out) const;

  // What was built, for reports.
  size_t skinTriangles() const { return skin_triangles_; }
  double renderSeconds() const { return render_seconds_; }
  double depthPixelsPerView() const { return depth_pixels_per_view_; }  // mean over the bank

 private:
  struct Crop {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // valid-pixel bounds, [x0, x1) × [y0, y1)
    std::vector<float> z;                // (y1 − y0) × (x1 − x0), row-major
  };
  CarvingSceneOptions options_;
  RigCalibration rig_;
  HandModel model_;
  std::vector<int> scanners_;                                           // rig indices
  std::vector<std::vector<std::optional<Eigen::Isometry3d>>> motions_;  // [bank pose][segment]
  std::vector<std::vector<Crop>> depth_;                                // [bank pose][scanner]
  size_t skin_triangles_ = 0;
  double render_seconds_ = 0;
  double depth_pixels_per_view_ = 0;
};

}  // namespace handscan::bench
