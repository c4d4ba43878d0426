// One-shot decoding of the red/blue de Bruijn stripe pattern in one camera image, into a range
// image.
//
// 1. Cells. Red, green and blue of each 2×2 RGGB cell (each pixel of RGB8), blue scaled to
//    balance the skin's weaker blue reflectance.
// 2. Scan lines cross the stripes: cell rows, or cell columns when the stripes run along the
//    rows in this camera. Which, and whether the projector's columns grow along the scan,
//    follow from the calibration: a run read backwards could match the pattern by chance.
// 3. Stripe centres: local maxima of the stripe light (the larger of red and balanced blue)
//    along each line, sub-pixel at the midpoint of the stripe's two flanks in its own channel
//    (half-way up from the dark beside it; its top is flat, lit over 80 % of the period), or a
//    parabola through the peak where a flank is not found; cells where green dominates (the
//    markers) are not stripes.
// 4. Runs: consecutive centres evenly spaced. A gap (missed stripe, shadow, occlusion edge) or
//    a squeeze (spurious stripe) ends one.
// 5. Windows: every n consecutive centres of a run that the pattern knows name the run's
//    offset. Consecutive windows naming the same offset form a segment; a segment of m windows
//    votes m for the label of each of its stripes. A missed or spurious stripe breaks the
//    windows around it, so its neighbours get scattered votes rather than a consistent wrong
//    one.
// 6. Stripe curves: each centre continues in the next line as its mutual nearest centre of the
//    same colour, unless the curve would kink (an occlusion edge, where a stripe jumps). A curve
//    takes the label that has most of its votes (min_agreement of them, at least
//    min_curve_votes, and the pattern's colour for that label); a centre whose own line voted
//    for another label gets none. This is voting along connected stripes (Pagès & Salvi's De
//    Bruijn stripe decoding; Schmalz & Angelopoulou's region adjacency for robustness): the
//    many lines crossing a curve outvote the few that a shadow, an occlusion edge or a marker
//    corrupts, and a curve too short for a window on its own lines (across a finger) gets its
//    label from the lines where it is long.
// 7. Lines check the curves: neighbouring labelled centres of a run must have consecutive
//    labels; a lone centre that disagrees with the stripes around it loses its label.
// 8. Positions are smoothed along each curve (a quadratic Savitzky–Golay fit over up to 9
//    lines), which cuts sensor noise without biasing curved stripes.
// 9. Every pixel between neighbouring centres with consecutive labels gets its projector column
//    by interpolation (the stripe's position on that pixel row, from the curve's slope), and
//    its ray meets that column's light surface, with the projector's distortion. Not filled:
//    a span much narrower or wider than both beside it (it runs from one surface onto another,
//    a finger's edge in front of another), a span whose surface turns by more than
//    max_bend_deg from the spans beside it on the line (an occlusion edge whose stripes happen
//    to follow on), a span steeper than max_slope_deg to the line of sight, stripes squeezed
//    closer than min_spacing_px; up to max_hidden_stripes missing stripes are bridged only
//    where marker light lies between and the missing stripes are found on lines before and
//    after.
// 10. A run's last centre (a filled span on one side only): the pixels from it towards its
//    stripe's flank on the open side see that stripe's own light, so they lie on the run's
//    surface. end_reach (¾) of the way out, at most half-way to the next centre: the flank's
//    half-height crossing is measured on 2×2 cells, and a pixel right at it is half lit by the
//    stripe (past a silhouette, the rest of it sees what lies behind). They take the column
//    map of the span inside, half its confidence, and no curve (the cross-check judges curves
//    by their spans). Without them a silhouette or an occlusion edge loses the part-period
//    between its last stripe and the edge.
#pragma once

#include <cmath>
#include <opencv2/core.hpp>
#include <optional>

#include "core/calibration.h"
#include "core/frame.h"
#include "processing/oneshot/pattern/stripe_pattern.h"

namespace handscan {

struct DecodeOptions {
  double min_level = 24;           // stripe peak (grey levels) at least
  float min_prominence = 4;        // stripe peak above the darker of its two sides (grey levels)
  double centre_edge_level = 0.5;  // centre: midpoint of the flanks at this share of the peak
                                   // above the dark beside it (0: parabola through the peak)
  bool line_smoothing = false;     // average three neighbouring lines before finding stripes
  double max_gap_change = 0.2;     // a curve ends where a gap to its neighbour changes more
  double max_sequence_gap = 1.6;   // the same for neighbouring curves in a sequence
  double max_gap = 1.3;            // consecutive centres farther than this × neighbours: run ends
  double max_span_change = 1.3;    // a span narrower or wider by this than both beside it: unfilled
  double min_spacing_px = 5;       // neighbouring centres closer than this are not used
  double max_kink_px = 2.5;        // a curve ends where it turns off its direction by more
  int max_hidden_stripes = 2;      // stripes a marker may hide between two found ones on a line
  int max_line_gap = 12;           // lines a stripe curve may skip where the stripe was missed
  int min_curve_length = 5;        // centres; shorter curves are fragments, stepped over
  double min_curve_votes = 3;      // window votes a stripe curve needs for a label
  double min_agreement = 0.66;     // share of its votes the curve's label must have
  int smooth_lines = 4;            // half-width (lines) of the smoothing along stripe curves
  int growth_rounds = 6;           // rounds of labelling curves from their labelled neighbours
  double growth_votes = 5;         // lines that must imply the same label for a curve
  double growth_agreement = 0.9;   // share of those lines
  double max_slope_deg = 75;       // spans on surfaces steeper than this to the view are dropped
  double max_bend_deg = 45;        // a span turned more than this from the spans beside: dropped
  double end_reach = 0.75;         // beyond a run's last centre, pixels out to this share of the
                                   // way to its stripe's flank are filled (its own light; 0: none)
  bool projector_map = false;      // also return each pixel's projector column
  bool curve_map = false;          // also return each pixel's stripe curve (for crossCheck)
};

struct StripeCentre {
  float u = 0, v = 0;  // pixels (after smoothing along the curve)
  float slope = 0;     // du/dv along the stripe, in scan coordinates
  int colour = 0;      // pattern symbol: 0 red, 1 blue
  float level = 0;
  bool marker_before = false;  // marker light on its line since the centre before it
  int label = -1;              // stripe index in the pattern, -1 when not decoded
  float agreement = 1;         // share of its curve's votes for that label
  int line = 0;                // scan line (cell row, or column when the scan is transposed)
  int curve = -1;              // stripe curve it belongs to (numbered per image)
  float flank_before = 0, flank_after = 0;  // pixels from the centre to its stripe's flanks
                                            // (half height) along its line; 0: not measured
};

struct RangeImage {
  cv::Mat depth;       // CV_32F, z in the camera frame (mm), NaN where not decoded
  cv::Mat confidence;  // CV_8U, 0 where not decoded; stripe contrast × label agreement, 1..255
  cv::Mat projector;   // CV_32F projector column (px), NaN where not decoded; projector_map only
  cv::Mat curve;       // CV_16U: 1 + the nearer centre's curve, 0 where not decoded; curve_map only
  std::vector<StripeCentre> centres;  // image coordinates, in scan-line order
  int curves = 0, curves_labelled = 0;
  int width = 0, height = 0;
  PixelFormat format = PixelFormat::kBayerRG8;
};

// Decodes one scanner camera's images. Construction precomputes what depends only on the
// calibration (scan direction, undistortion grids); decode() is a pure function of the image.
// \context decode() is const and safe to call from several threads at once.
class StripeDecoder {
 public:
  StripeDecoder(const PinholeModel& camera, const PinholeModel& projector,
                const StripePattern& pattern, const DecodeOptions& options = {});

  RangeImage decode(const uint8_t* data, int width, int height, PixelFormat format) const;
  // The same into `out`, reusing its buffers (a streaming caller keeps one per camera).
  void decode(const uint8_t* data, int width, int height, PixelFormat format,
              RangeImage* out) const;

  // Fills depth, confidence (and projector) from `out->centres` and their labels again: after a
  // caller took labels away (the cross-check between views).
  void fill(RangeImage* out) const;

  const PinholeModel& camera() const { return camera_; }
  const StripePattern& pattern() const { return pattern_; }
  // Depth (camera z, mm) where the ray of pixel (u, v) meets the light surface of projector
  // column `column`, NaN when they do not meet in front of both (the fast path, as decode()).
  // `row`: the projector row guess (NaN: none), updated; `iterations` refine it.
  float depthAtColumn(float u, float v, float column, float* row, int iterations) const {
    const bool guess = std::isfinite(*row);
    if (!guess) *row = static_cast<float>(projector_.K(1, 2));
    return depthAt(u, v, column, row, guess ? iterations : iterations + 2);
  }
  // Undistorted normalised coordinates of pixel (u, v), from the precomputed grid.
  Eigen::Vector2f normalised(float u, float v) const {
    Eigen::Vector2f n;
    cam_grid_.at(u, v, &n.x(), &n.y());
    return n;
  }
  bool transposed() const { return transposed_; }

 private:
  // Undistorted normalised coordinates on a grid of pixels, bilinearly interpolated.
  struct UndistortGrid {
    int step = 8, nx = 0, ny = 0;
    std::vector<float> x, y;
    void build(const PinholeModel& m, int step);
    void at(float u, float v, float* xn, float* yn) const;
  };
  // Depth (camera z) where the ray of pixel (u, v) meets projector column `column`; `row` is
  // the projector row guess, updated (each iteration refines it). NaN when they do not meet in
  // front of both.
  float depthAt(float u, float v, float column, float* row, int iterations) const;
  // The same on the ray of normalised coordinates (xn, yn).
  float depthOnRay(float xn, float yn, float column, float* row, int iterations) const;
  struct Filler;  // steps 9 and 10 of fill()

  PinholeModel camera_, projector_;
  const StripePattern& pattern_;
  DecodeOptions o_;
  bool transposed_ = false;
  int direction_ = 1;  // +1: labels grow along the scan
  UndistortGrid cam_grid_, proj_grid_;
  Eigen::Matrix3f A_;  // camera frame → projector frame rotation
  Eigen::Vector3f a_;  // camera centre in the projector frame
};

// Convenience: builds a decoder for one image.
RangeImage decodeStripes(const uint8_t* data, int width, int height, PixelFormat format,
                         const PinholeModel& camera, const PinholeModel& projector,
                         const StripePattern& pattern, const DecodeOptions& options = {});

// The point where the ray of camera pixel (u, v) meets the light surface of projector column
// `column` (with the projector's distortion), or nothing when they do not meet in front of both.
// Exact (iterated to 1e-4 px); the reference the decoder's fast path is tested against.
std::optional<Eigen::Vector3d> intersectColumn(const PinholeModel& camera, double u, double v,
                                               const PinholeModel& projector, double column);

}  // namespace handscan
