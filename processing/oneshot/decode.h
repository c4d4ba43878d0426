// One-shot decoding of the red/blue de Bruijn stripe pattern in one camera image, into a range
// image. *(In progress: issue 5. Colour separation, stripe detection, window decoding with
// voting, per-pixel projector columns and triangulation against the projector's light planes.)*
//
// Along each row of 2×2 RGGB cells, stripe centres are the local maxima of the stripe light
// (red, and blue scaled to balance the skin's weaker blue reflectance), sub-pixel by a parabola
// through the peak; green-dominant cells (the markers) are not stripes. Consecutive centres
// closer than 1.6 local periods form a run; a gap, a shadow or an occlusion boundary ends it.
// Every window of n stripes of a run that the pattern knows votes for the run's offset (and
// its direction: a camera may see the stripes mirrored); a run is labelled only when at least
// two windows and 75 % of its windows agree, so a missed or spurious stripe (which breaks the
// windows around it) cannot propagate a wrong label: the run is rejected instead. This follows
// the voting along connected stripes of Pagès & Salvi's De Bruijn stripe decoding, simplified
// to rows. Between two labelled centres of a run the projector column is interpolated, giving a
// projector column for every pixel of the run, then a 3-D point by intersecting the pixel's ray
// with that column's light plane (with the projector's distortion).
#pragma once

#include <opencv2/core.hpp>

#include "processing/core/calibration.h"
#include "processing/core/frame.h"
#include "processing/oneshot/pattern/stripe_pattern.h"

namespace handscan {

struct DecodeOptions {
  double min_level = 24;  // stripe peak (grey levels) at least
  double max_gap = 1.6;   // consecutive centres farther than this × period: the run ends
  int min_votes = 2;      // windows that must agree on a run's offset
  double min_agreement = 0.75;
};

struct StripeCentre {
  double u = 0, v = 0;  // pixels
  int colour = 0;       // pattern symbol: 0 red, 1 blue
  float level = 0;
  int label = -1;  // stripe index in the pattern, -1 when not decoded
};

struct RangeImage {
  cv::Mat depth;      // CV_32F, z in the camera frame (mm), NaN where not decoded
  cv::Mat projector;  // CV_32F, projector column (px), NaN where not decoded
  std::vector<StripeCentre> centres;
  int runs = 0, runs_labelled = 0;
};

// \context Pure function; safe from any thread.
RangeImage decodeStripes(const uint8_t* data, int width, int height, PixelFormat format,
                         const PinholeModel& camera, const PinholeModel& projector,
                         const StripePattern& pattern, const DecodeOptions& options = {});

// The point where the ray of camera pixel (u, v) meets the light surface of projector column
// `column` (with the projector's distortion), or nothing when they do not meet in front of both.
std::optional<Eigen::Vector3d> intersectColumn(const PinholeModel& camera, double u, double v,
                                               const PinholeModel& projector, double column);

}  // namespace handscan
