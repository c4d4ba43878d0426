// The stripe decoder's steps (decode.h describes each), one function per step over the state
// they share, so that each can be read and tested on its own (decode_steps_test.cpp).
// StripeDecoder::decode runs them in order; nothing else in the tree needs this header.
#pragma once

#include <algorithm>
#include <cstdint>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

#include "core/frame.h"
#include "processing/oneshot/decode.h"
#include "processing/oneshot/pattern/stripe_pattern.h"

namespace handscan::decode_steps {

constexpr int kNone = -1;

// One stripe centre on a scan line, in scan coordinates: s along the line, t across it (pixels).
struct Node {
  float s, t, level;
  float flank_before = 0,
        flank_after = 0;  // from the centre to its flanks along the line (0: none)
  float slope = 0;        // ds/dt along the curve
  int colour;
  bool marker = false;  // marker light between this centre and the one before it on its line
  int label = kNone;
  int own_label = kNone;  // what this line's windows say
  float own_w = 0;
  float agreement = 1;  // share of the curve's votes for its label
  int next = kNone, prev = kNone;
  int curve = kNone;
};

// What the steps share. One per thread, kept between images: a streaming caller decodes many
// images of one size, and the buffers keep their memory.
struct DecodeState {
  // 1. The colour planes with a scan line per row (r, g, b; rt, gt, bt spare).
  cv::Mat r, g, b, rt, gt, bt;
  bool bayer = true;
  float line_px = 2;  // pixels between lines
  float beta = 1;     // blue's balance against red
  int lines = 0, along = 0;
  // 3. The centres, line by line: line y's are nodes[first[y], first[y + 1]).
  std::vector<Node> nodes;
  std::vector<int> first;
  // 4. starts[i]: centre i begins a run on its line.
  std::vector<uint8_t> starts;
  // 6. Each centre's curve (numbered from 0), how many there are, and each curve's label from
  // the windows along its sequence (label, weight; kNone: none).
  std::vector<int> curve;
  int curves = 0;
  std::vector<std::pair<int, float>> sequence_votes;
  int curves_labelled = 0;
  // Working memory of the steps.
  std::vector<float> level, smooth_s, slope, grow_total;
  std::vector<int> curve_len, succ, pred, pairs_begin, pairs_to, pairs_count, preds, curve_colour;
  std::vector<uint64_t> edges;
  std::vector<std::pair<int, float>> grow;
  std::vector<int> window_offset, window_code;
};

// The de Bruijn windows along `len` consecutive stripes (colourOf(j): stripe j's symbol): each
// window of `pattern`'s length that the pattern knows names the offset of the first stripe;
// consecutive windows naming one offset form a segment, and each stripe q of a segment of m
// windows gets vote(q, label, c, m), c the segment's windows that contain it, for every label
// inside the pattern. `dir` < 0: the pattern's columns fall along the scan.
// `offset` and `code`: working memory, kept by the caller between calls.
template <class ColourOf, class Vote>
void voteWindows(const StripePattern& pattern, int dir, int len, ColourOf colourOf, Vote vote,
                 std::vector<int>& offset, std::vector<int>& code) {
  const int n = pattern.spec().window;
  if (len < n) return;
  offset.assign(static_cast<size_t>(len - n + 1), INT32_MIN);
  code.resize(static_cast<size_t>(n));
  for (int j = 0; j + n <= len; ++j) {
    for (int k = 0; k < n; ++k)
      code[static_cast<size_t>(k)] = colourOf(j + k);
    if (dir < 0) std::reverse(code.begin(), code.end());
    const int f = pattern.locate(code);
    if (f >= 0) offset[static_cast<size_t>(j)] = dir > 0 ? f - j : f + n - 1 + j;
  }
  for (int j = 0; j + n <= len;) {
    int k = j;
    while (k + n <= len && offset[static_cast<size_t>(k)] == offset[static_cast<size_t>(j)])
      ++k;
    const int off = offset[static_cast<size_t>(j)];
    const int m = k - j;
    if (off != INT32_MIN)
      for (int q = j; q < k + n - 1; ++q) {
        const int label = off + dir * q;
        const int c = std::min(q, k - 1) - std::max(q - n + 1, j) + 1;
        if (label >= 0 && label < pattern.stripeCount()) vote(q, label, c, m);
      }
    j = std::max(k, j + 1);
  }
}
template <class ColourOf, class Vote>
void voteWindows(const StripePattern& pattern, int dir, int len, ColourOf colourOf, Vote vote) {
  std::vector<int> offset, code;
  voteWindows(pattern, dir, len, colourOf, vote, offset, code);
}

// 1. Cells: the image's colour planes (one cell per 2×2 RGGB block, a pixel of RGB8), as scan
// lines (transposed when the lines are the image's columns), blue balanced against red.
void cellPlanes(const uint8_t* data, int width, int height, PixelFormat format, bool transposed,
                bool line_smoothing, DecodeState& st);
// 2–3. The stripe centres on each line.
void findCentres(const DecodeOptions& o, DecodeState& st);
// 4. Runs of evenly spaced centres.
void findRuns(const DecodeOptions& o, DecodeState& st);
// 5. Each centre's own label, from the windows along its run (a majority of weighted votes).
void voteLineWindows(const StripePattern& pattern, int dir, DecodeState& st);
// 6. Stripe curves: mutual nearest same-colour centres on neighbouring lines, no kinks, no
// jump in the gap to a neighbour.
void linkCurves(const DecodeOptions& o, DecodeState& st);
// 6. Curves continued across a few lines where the stripe was missed, led by a neighbour.
void bridgeGaps(const DecodeOptions& o, DecodeState& st);
// 6. The curves numbered.
void numberCurves(DecodeState& st);
// 6. The curves side by side in sequences across the surface, and the windows along them.
void voteSequences(const DecodeOptions& o, const StripePattern& pattern, int dir, DecodeState& st);
// 6. Each curve's label from its lines' votes and its sequence's.
void labelCurves(const DecodeOptions& o, const StripePattern& pattern, DecodeState& st);
// 6. Unlabelled curves beside labelled ones take the label their neighbours imply.
void growLabels(const DecodeOptions& o, const StripePattern& pattern, int dir, DecodeState& st);
// 7. A short group of consecutive labels on a line, next to a longer disagreeing one, loses
// its labels.
void checkLines(int window, int dir, DecodeState& st);
// 8. Positions smoothed along the curves (Savitzky–Golay), slopes from the same fit.
void smoothCurves(const DecodeOptions& o, DecodeState& st);

}  // namespace handscan::decode_steps
