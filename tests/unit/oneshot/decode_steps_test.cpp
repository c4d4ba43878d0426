// The stripe decoder's steps (processing/oneshot/decode_steps.h), each on input made for it:
// what a step is for, checked without the others.
#include "processing/oneshot/decode_steps.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace handscan::decode_steps {
namespace {

// A state whose line y holds the centres at `s[y]` (all red unless `colour` says otherwise).
DecodeState linesOf(const std::vector<std::vector<float>>& s, float line_px = 2,
                    const std::vector<std::vector<int>>& colour = {}) {
  DecodeState st;
  st.lines = static_cast<int>(s.size());
  st.line_px = line_px;
  st.first.assign(s.size() + 1, 0);
  for (size_t y = 0; y < s.size(); ++y) {
    st.first[y] = static_cast<int>(st.nodes.size());
    for (size_t i = 0; i < s[y].size(); ++i) {
      Node n{};
      n.s = s[y][i];
      n.t = line_px * static_cast<float>(y);
      n.colour = colour.empty() ? 0 : colour[y][i];
      n.level = 100;
      st.nodes.push_back(n);
    }
  }
  st.first[s.size()] = static_cast<int>(st.nodes.size());
  st.starts.assign(st.nodes.size(), 0);
  for (size_t y = 0; y < s.size(); ++y)
    if (st.first[y] < st.first[y + 1]) st.starts[static_cast<size_t>(st.first[y])] = 1;
  return st;
}

TEST(DecodeSteps, CellPlanesSplitTheBayerCellsAndTransposeTheLines) {
  // 4 × 2 RGGB: two cells side by side.
  const uint8_t img[] = {10, 20, 30, 40,  //
                         60, 70, 80, 90};
  DecodeState st;
  cellPlanes(img, 4, 2, PixelFormat::kBayerRG8, false, false, st);
  ASSERT_EQ(st.r.rows, 1);
  ASSERT_EQ(st.r.cols, 2);
  EXPECT_EQ(st.r.at<uint8_t>(0, 0), 10);
  EXPECT_EQ(st.r.at<uint8_t>(0, 1), 30);
  EXPECT_EQ(st.g.at<uint8_t>(0, 0), (20 + 60) / 2);
  EXPECT_EQ(st.b.at<uint8_t>(0, 1), 90);
  EXPECT_EQ(st.lines, 1);
  EXPECT_EQ(st.along, 2);
  EXPECT_EQ(st.line_px, 2);
  cellPlanes(img, 4, 2, PixelFormat::kBayerRG8, true, false, st);
  EXPECT_EQ(st.lines, 2);  // a line per cell column
  EXPECT_EQ(st.along, 1);
  EXPECT_EQ(st.r.at<uint8_t>(1, 0), 30);
  // RGB8: a cell per pixel, one pixel between lines.
  const uint8_t rgb[] = {1, 2, 3, 4, 5, 6};
  cellPlanes(rgb, 2, 1, PixelFormat::kRGB8, false, false, st);
  EXPECT_EQ(st.line_px, 1);
  EXPECT_EQ(st.b.at<uint8_t>(0, 1), 6);
  EXPECT_FALSE(st.bayer);
}

// An RGB8 line with red stripes of a raised-cosine profile centred at `centres` (pixels), and a
// green marker blob at `marker`.
std::vector<uint8_t> stripeLine(int width, const std::vector<double>& centres, double marker) {
  std::vector<uint8_t> px(static_cast<size_t>(3 * width), 5);
  for (int x = 0; x < width; ++x) {
    double red = 5;
    for (double c : centres)
      if (std::abs(x - c) < 4)
        red = std::max(red, 5 + 190 * 0.5 * (1 + std::cos(M_PI * (x - c) / 4)));
    px[static_cast<size_t>(3 * x)] = static_cast<uint8_t>(std::lround(red));
    if (std::abs(x - marker) < 2) px[static_cast<size_t>(3 * x + 1)] = 220;
  }
  return px;
}

TEST(DecodeSteps, FindCentresFindsEachStripeToATenthOfAPixelAndNotTheMarker) {
  const std::vector<double> centres = {20.3, 32.0, 43.7, 67.5};
  const auto line = stripeLine(90, centres, 55);
  DecodeState st;
  cellPlanes(line.data(), 90, 1, PixelFormat::kRGB8, false, false, st);
  DecodeOptions o;
  findCentres(o, st);
  ASSERT_EQ(st.nodes.size(), centres.size());
  for (size_t i = 0; i < centres.size(); ++i) {
    EXPECT_NEAR(st.nodes[i].s, centres[i], 0.1) << i;
    EXPECT_EQ(st.nodes[i].colour, 0);
    EXPECT_GT(st.nodes[i].flank_before, 0);
  }
  // The marker lies between the third and fourth stripes.
  EXPECT_FALSE(st.nodes[2].marker);
  EXPECT_TRUE(st.nodes[3].marker);
  EXPECT_EQ(st.first, (std::vector<int>{0, 4}));
}

TEST(DecodeSteps, FindRunsEndsARunAtAGapAndAtASqueeze) {
  DecodeOptions o;  // max_gap 1.3
  // A missed stripe (a gap of 30 among 10s) and a spurious centre (3 px from a stripe): a
  // centre whose gaps on its two sides disagree by more than max_gap stands alone, so the
  // centres on either side of the gap, and the spurious one with its neighbour, are runs of
  // their own, and the evenly spaced stretches between are runs.
  DecodeState st = linesOf({{0, 10, 20, 30, 60, 70, 80, 90, 100}, {0, 10, 20, 23, 33, 43, 53}});
  findRuns(o, st);
  const std::vector<uint8_t> expected = {1, 0, 0, 1, 1, 1, 0, 0, 0,  //
                                         1, 0, 1, 1, 1, 0, 0};
  EXPECT_EQ(st.starts, expected);
}

TEST(DecodeSteps, VoteWindowsNamesEveryStripeOfThePatternsOwnSequence) {
  const StripePattern pattern;
  const int n = pattern.spec().window, from = 40, len = 15;
  std::vector<int> label(len, kNone), count(len, 0);
  const auto colours = [&](int j) { return pattern.symbol(from + j); };
  voteWindows(pattern, 1, len, colours, [&](int q, int l, int c, int m) {
    EXPECT_EQ(m, len - n + 1);  // one segment: every window agrees
    label[static_cast<size_t>(q)] = l;
    count[static_cast<size_t>(q)] = c;
  });
  for (int q = 0; q < len; ++q) {
    EXPECT_EQ(label[static_cast<size_t>(q)], from + q);
    // The stripes at the ends are in one window, the middle ones in n.
    EXPECT_EQ(count[static_cast<size_t>(q)], std::min({q + 1, len - q, n}));
  }
  // Read against the scan (the projector's columns falling along it): the same labels.
  std::fill(label.begin(), label.end(), kNone);
  voteWindows(
      pattern, -1, len, [&](int j) { return pattern.symbol(from + len - 1 - j); },
      [&](int q, int l, int, int) { label[static_cast<size_t>(q)] = l; });
  for (int q = 0; q < len; ++q)
    EXPECT_EQ(label[static_cast<size_t>(q)], from + len - 1 - q);
  // Shorter than a window: no vote.
  bool voted = false;
  voteWindows(pattern, 1, n - 1, colours, [&](int, int, int, int) { voted = true; });
  EXPECT_FALSE(voted);
}

TEST(DecodeSteps, VoteLineWindowsGivesEachCentreOfARunItsLabel) {
  const StripePattern pattern;
  const int from = 100, len = 12;
  std::vector<float> s;
  std::vector<int> colour;
  for (int i = 0; i < len; ++i) {
    s.push_back(10.f * static_cast<float>(i));
    colour.push_back(pattern.symbol(from + i));
  }
  DecodeState st = linesOf({s}, 2, {colour});
  voteLineWindows(pattern, 1, st);
  for (int i = 0; i < len; ++i) {
    EXPECT_EQ(st.nodes[static_cast<size_t>(i)].own_label, from + i) << i;
    EXPECT_GT(st.nodes[static_cast<size_t>(i)].own_w, 0);
  }
}

TEST(DecodeSteps, LinkCurvesJoinsNeighboursOnTheNextLineButNotAcrossAKink) {
  DecodeOptions o;  // max_kink_px 2.5
  // Three stripes, straight down over five lines; the middle one jumps 3 px on the last.
  DecodeState st = linesOf({{10, 30, 50}, {10, 30, 50}, {10, 30, 50}, {10, 30, 50}, {10, 33, 50}});
  findRuns(o, st);
  linkCurves(o, st);
  numberCurves(st);
  EXPECT_EQ(st.nodes[0].next, 3);
  EXPECT_EQ(st.nodes[3].prev, 0);
  EXPECT_EQ(st.nodes[10].next, kNone);  // the kink ends the middle curve
  EXPECT_EQ(st.nodes[13].prev, kNone);
  EXPECT_EQ(st.curves, 4);
  EXPECT_EQ(st.curve[0], st.curve[12]);
  EXPECT_NE(st.curve[1], st.curve[13]);
}

TEST(DecodeSteps, BridgeGapsJoinsAStripeMissedOnTwoLinesWhereItsNeighboursSayItComesBack) {
  DecodeOptions o;  // max_line_gap 12
  // Three stripes (colours 0, 1, 2) down 8 lines; the middle one missed on lines 3 and 4.
  auto state = [](float back_at) {
    std::vector<std::vector<float>> s;
    std::vector<std::vector<int>> c;
    for (int y = 0; y < 8; ++y) {
      if (y == 3 || y == 4) {
        s.push_back({10, 50});
        c.push_back({0, 2});
      } else {
        s.push_back({10, y > 4 ? back_at : 30.f, 50});
        c.push_back({0, 1, 2});
      }
    }
    return linesOf(s, 2, c);
  };
  DecodeState st = state(30);
  findRuns(o, st);
  linkCurves(o, st);
  EXPECT_EQ(st.nodes[7].next, kNone) << "the curve ends at the gap before the bridge";
  bridgeGaps(o, st);
  numberCurves(st);
  // Line 2's middle centre (node 7) goes on to line 5's (node 14: lines 3 and 4 have two each).
  EXPECT_EQ(st.nodes[7].next, 14);
  EXPECT_EQ(st.nodes[14].prev, 7);
  EXPECT_EQ(st.curves, 3);
  EXPECT_EQ(st.curve[1], st.curve[20]) << "line 0's middle centre and line 7's";

  // Where it comes back 10 px off the place its neighbours predict, it is another stripe.
  DecodeState off = state(40);
  findRuns(o, off);
  linkCurves(o, off);
  bridgeGaps(o, off);
  numberCurves(off);
  EXPECT_EQ(off.nodes[7].next, kNone);
  EXPECT_EQ(off.curves, 4);
}

// Stripes from..from+12 of the pattern, straight down 20 lines 2 px apart, 20 px apart along
// them; line y crosses only the four stripes floor(y/2) .. floor(y/2)+3, fewer than a window's 7.
DecodeState staircase(const StripePattern& pattern, int from) {
  std::vector<std::vector<float>> s(20);
  std::vector<std::vector<int>> c(20);
  for (int y = 0; y < 20; ++y)
    for (int i = y / 2; i < y / 2 + 4; ++i) {
      s[static_cast<size_t>(y)].push_back(10.f + 20.f * static_cast<float>(i));
      c[static_cast<size_t>(y)].push_back(pattern.symbol(from + i));
    }
  return linesOf(s, 2, c);
}

TEST(DecodeSteps, VoteSequencesLabelsCurvesSideBySideThatNoLineCrossesEnoughOf) {
  const StripePattern pattern;
  DecodeOptions o;      // min_curve_length 5
  const int from = 40;  // of the 128 stripes of B(2, 7)
  DecodeState st = staircase(pattern, from);
  // No line alone names a stripe: each crosses four, a window is seven.
  voteLineWindows(pattern, 1, st);
  for (const Node& n : st.nodes)
    ASSERT_EQ(n.own_label, kNone);
  findRuns(o, st);
  linkCurves(o, st);
  numberCurves(st);
  ASSERT_EQ(st.curves, 13);
  voteSequences(o, pattern, 1, st);
  // Stripe i's curve, through its first centre (on line max(0, 2(i-3))).
  auto curveOf = [&](int i) {
    for (size_t k = 0; k < st.nodes.size(); ++k)
      if (st.nodes[k].s == 10.f + 20.f * static_cast<float>(i)) return st.curve[k];
    return kNone;
  };
  // Stripes 2..10 cross at least 5 lines (the rest are fragments, stepped over): one sequence
  // of 9 curves, 3 windows, each curve named by the windows that contain it.
  for (int i = 2; i <= 10; ++i) {
    const auto& v = st.sequence_votes[static_cast<size_t>(curveOf(i))];
    EXPECT_EQ(v.first, from + i) << "stripe " << i;
    EXPECT_GT(v.second, 0) << "stripe " << i;
  }
  for (int i : {0, 1, 11, 12})
    EXPECT_EQ(st.sequence_votes[static_cast<size_t>(curveOf(i))].first, kNone) << "fragment " << i;
}

TEST(DecodeSteps, GrowLabelsGivesAnUnlabelledCurveTheLabelItsLabelledNeighbourImplies) {
  const StripePattern pattern;
  DecodeOptions o;  // growth_votes 5, growth_agreement 0.9
  const int l = 100;
  // Two stripes down 6 lines: the left one labelled l, the right one not.
  auto grown = [&](int right_colour) {
    std::vector<std::vector<float>> s(6, std::vector<float>{10, 30});
    std::vector<std::vector<int>> c(6, std::vector<int>{pattern.symbol(l), right_colour});
    DecodeState st = linesOf(s, 2, c);
    findRuns(o, st);
    linkCurves(o, st);
    numberCurves(st);
    for (size_t k = 0; k < st.nodes.size(); k += 2)
      st.nodes[k].label = l;
    growLabels(o, pattern, 1, st);
    return st;
  };
  const DecodeState st = grown(pattern.symbol(l + 1));
  for (size_t k = 1; k < st.nodes.size(); k += 2)
    EXPECT_EQ(st.nodes[k].label, l + 1) << k;
  // A curve whose colour is not the implied label's stays unlabelled.
  const DecodeState wrong = grown(1 - pattern.symbol(l + 1));  // two colours
  for (size_t k = 1; k < wrong.nodes.size(); k += 2)
    EXPECT_EQ(wrong.nodes[k].label, kNone) << k;
}

TEST(DecodeSteps, LabelCurvesTakesTheMajorityAndCheckLinesDropsAShortDisagreeingGroup) {
  const StripePattern pattern;
  DecodeOptions o;
  // One curve over 6 lines whose lines voted 5 × label 8 and once label 30.
  std::vector<std::vector<float>> s(6, std::vector<float>{10});
  std::vector<std::vector<int>> colour(6, std::vector<int>{pattern.symbol(8)});
  DecodeState st = linesOf(s, 2, colour);
  findRuns(o, st);
  linkCurves(o, st);
  numberCurves(st);
  ASSERT_EQ(st.curves, 1);
  for (auto& n : st.nodes)
    n.own_label = 8, n.own_w = 2;
  st.nodes[2].own_label = 30;
  st.sequence_votes.assign(1, {kNone, 0.f});
  labelCurves(o, pattern, st);
  EXPECT_EQ(st.curves_labelled, 1);
  for (size_t i = 0; i < st.nodes.size(); ++i)
    EXPECT_EQ(st.nodes[i].label, i == 2 ? kNone : 8) << i;  // its own line said otherwise

  // A line labelled 3 4 5 6 7 8 9 then 20 21: the short group beside the long one goes.
  DecodeState line = linesOf({{0, 10, 20, 30, 40, 50, 60, 70, 80}});
  const int labels[] = {3, 4, 5, 6, 7, 8, 9, 20, 21};
  for (size_t i = 0; i < 9; ++i)
    line.nodes[i].label = labels[i];
  checkLines(pattern.spec().window, 1, line);
  for (size_t i = 0; i < 9; ++i)
    EXPECT_EQ(line.nodes[i].label, i < 7 ? labels[i] : kNone) << i;
}

TEST(DecodeSteps, SmoothCurvesKeepsAStraightStripeAndMeasuresItsSlope) {
  DecodeOptions o;
  // s = 10 + 0.5 t on 9 lines 2 px apart, with ±0.2 px of alternating noise.
  std::vector<std::vector<float>> s;
  for (int y = 0; y < 9; ++y)
    s.push_back({10 + 0.5f * 2.f * static_cast<float>(y) + (y % 2 ? 0.2f : -0.2f)});
  DecodeState st = linesOf(s);
  findRuns(o, st);
  linkCurves(o, st);
  for (auto& n : st.nodes)
    n.label = 5;
  smoothCurves(o, st);
  // The middle centre has 4 lines on each side: the fit takes the noise out.
  const Node& mid = st.nodes[4];
  EXPECT_NEAR(mid.s, 10 + 0.5f * 8, 0.08);
  EXPECT_NEAR(mid.slope, 0.5, 0.02);
  // An unlabelled centre is left where it was.
  DecodeState one = linesOf({{7.3f}});
  smoothCurves(o, one);
  EXPECT_EQ(one.nodes[0].s, 7.3f);
  EXPECT_EQ(one.nodes[0].slope, 0);
}

}  // namespace
}  // namespace handscan::decode_steps
