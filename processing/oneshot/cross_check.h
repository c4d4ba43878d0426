// The scanner views of one frame set check each other's stripe labels. A wrong label moves a
// whole stripe curve's surface by a few millimetres: off the surface that other cameras see. A
// decoded point that floats in front of what another camera sees along the same ray (that
// camera would see it, and does not) is in conflict with that camera; a point that another
// camera decoded within `agree_mm` is confirmed. Curves whose sampled points are in conflict
// and unconfirmed lose their labels, and so do curves that confirmed points of other views
// contradict (a surface decoded too far, behind the true one); their views are filled again.
// With two views that disagree and no third, both lose the curve: rejected, not guessed.
// A label dozens of stripes out throws its curve hundreds of millimetres along the ray, often
// where no other camera sees a surface to contradict it: points outside the set's box (all but
// the outermost outlier_share of the set's points on each axis, widened by volume_margin_mm)
// count as conflicts on their own. Then curves left without a label (too short across a
// finger for a window, broken by markers) may take one from the other views: of the labels of
// their colour, the one under which the other cameras' surfaces confirm most of their sampled
// centres, when it is clear of the runner-up (multi-view consistency, as Kawasaki, Furukawa
// et al. use it for grid patterns). Where the others decoded no surface (a finger that no view
// could label alone), a sampled centre counts as confirmed when transfer_stripe_views of them
// see a stripe centre of its colour, unlabelled or with that label, where the label puts it:
// under a wrong label the point lies off the surface, where a camera sees a stripe centre only
// by chance. Last, pixel by pixel, carveFreeSpace (below).
#pragma once

#include <vector>

#include "processing/oneshot/decode.h"

namespace handscan {

struct CrossCheckOptions {
  int step = 4;                   // pixels between the sampled points of each view
  double agree_mm = 1.5;          // depth along the other camera's ray: the same surface
  double conflict_mm = 2.0;       // in front of the other camera's surface by this: a conflict
  double min_share = 0.3;         // share of a curve's samples in conflict that rejects it
  double outlier_share = 0.005;   // the set's box: all but this share of its points per axis end
  double volume_margin_mm = 30;   // and this much more; curves mostly outside it are rejected
  bool label_transfer = true;     // curves left without a label take the one the others confirm
  int transfer_min_centres = 3;   // curves at least this long
  int transfer_samples = 12;      // centres tried per curve
  double transfer_share = 0.6;    // share of them the winning label must land on another surface
  double transfer_rival = 0.34;   // and the runner-up no more than this × the winner's
  int transfer_stripe_views = 2;  // or, where no surface is decoded, views seeing its stripe
  double transfer_stripe_px = 1;  // within this of a centre of its colour
  bool pixels = true;             // then every pixel in front of another view's surface goes
};

struct CrossCheckStats {
  int curves = 0, rejected = 0, transferred = 0;
  size_t pixels_removed = 0;
};

// `decoders[k]` decoded `ranges[k]` with DecodeOptions::curve_map; all views of one set.
// \context Not thread-safe on the same ranges; pure otherwise.
CrossCheckStats crossCheck(const std::vector<const StripeDecoder*>& decoders,
                           const std::vector<RangeImage*>& ranges,
                           const CrossCheckOptions& options = {});

// Free-space carving, pixel by pixel: a decoded point that lies in front of the surface another
// view sees along the ray to it (by more than conflict_mm, nearer than all of that view's 3×3
// neighbourhood) cannot be there — that view would have seen it — unless a third view confirms
// it (then that view's surface is the one too far); and so do points outside the set's box.
// Such pixels are cleared (depth, confidence, projector and curve maps); fill() would bring
// them back. Returns how many. crossCheck runs it last, with options.pixels.
// \context Parallel over the views (oneTBB); not thread-safe on the same ranges.
size_t carveFreeSpace(const std::vector<const StripeDecoder*>& decoders,
                      const std::vector<RangeImage*>& ranges,
                      const CrossCheckOptions& options = {});

}  // namespace handscan
