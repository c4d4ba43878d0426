// One-shot decoding of the red/blue de Bruijn stripe pattern in one camera image, into a range
// image. *(In progress: issue 5.)*
//
// The scan lines cross the stripes: image rows, or columns when the stripes run along the rows
// in this camera; which, and whether the projector's columns grow along the scan, follow from
// the calibration (a run read backwards could match the pattern by chance). Along each line of
// 2×2 RGGB cells, stripe centres are the local maxima of the stripe light (red, and blue scaled
// to balance the skin's weaker blue reflectance), sub-pixel by a parabola through the peak;
// green-dominant cells (the markers) are not stripes. Consecutive centres evenly spaced form a
// run; a gap (missed stripe, shadow, occlusion edge) or a squeeze (spurious one) ends it. Each
// window of n stripes of a run that the pattern knows names the run's offset; consecutive
// windows naming the same offset form a segment, labelled when it has min_votes windows, so a
// bad stripe breaks the windows around it and the stripes there get no label rather than a
// wrong one. Centres are then linked from line to line into stripe curves (nearest centre of
// the same colour); a curve takes the label its decoded centres agree on (9 in 10), which
// reaches lines too short to decode on their own (across a finger, beside a marker), or loses
// them all when they disagree — voting along connected stripes, after Pagès & Salvi's De Bruijn
// stripe decoding. Between neighbouring centres with consecutive labels the projector column is
// interpolated for every pixel, and the pixel's ray is met with that column's light surface
// (with the projector's distortion).
#pragma once

#include <opencv2/core.hpp>

#include "processing/core/calibration.h"
#include "processing/core/frame.h"
#include "processing/oneshot/pattern/stripe_pattern.h"

namespace handscan {

struct DecodeOptions {
  double min_level = 24;      // stripe peak (grey levels) at least
  double max_gap = 1.6;       // consecutive centres farther than this × period: the run ends
  int min_votes = 4;          // windows that must agree on a run's offset
  double min_spacing_px = 6;  // neighbouring stripe centres closer than this are not used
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
