// What a calibration can recover of a simulated rig whose lenses the calibration's model cannot
// hold (the thin prism, effects.h's LensModel): each camera as the five-coefficient model best
// holds its true lens. Against it, a calibration's error is its statistical error, which its σ
// predicts; the fit's own difference from the truth is the model's bias, which no σ drawn from
// the residuals can see (docs/calibration.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>

#include "core/calibration.h"
#include "simulator/effects.h"

namespace handscan::sim {

struct ModelFitOptions {
  // Where the fitted points lie: a grid of pixels over the image (inside `margin_px`), each at
  // `depths` depths from near_mm to far_mm along the optical axis (the calibration board's
  // range in the simulated rig, focus_mm ± 100).
  int columns = 33, rows = 25, depths = 5;
  double margin_px = 20, near_mm = 420, far_mm = 620;
  bool fix_k3 = true;  // as the rig solver does by default
};

// `truth` fitted with the five-coefficient model (OpenCV's calibrateCamera, started at the truth)
// to where the true lens, camera c's thin prism in direction thinPrismAngle(seed, c) included,
// images the grid's points. The projector is the truth's (it has no prism).
RigCalibration fitFiveCoefficientModel(const RigCalibration& truth, const LensModel& lens,
                                       uint64_t seed, const ModelFitOptions& options = {});

// A simulated clip's thin prism as clip.yaml records it: the lens's s and the seed its cameras'
// directions come from; nothing when the clip's lens has no prism (the truth is then what the
// model holds). Throws std::invalid_argument naming clip.yaml, the field and its value when it
// cannot be read.
struct ClipPrism {
  LensModel lens;
  uint64_t seed = 0;
};
std::optional<ClipPrism> readClipPrism(const std::filesystem::path& clip);

// For a simulated clip: its truth/rig.yaml fitted as above with readClipPrism's lens and seed;
// nothing without a prism. Throws as readClipPrism does, CalibrationError for truth/rig.yaml.
std::optional<RigCalibration> fitFiveCoefficientModel(const std::filesystem::path& clip,
                                                      const ModelFitOptions& options = {});

}  // namespace handscan::sim
