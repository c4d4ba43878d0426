#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "processing/oneshot/pattern/stripe_pattern.h"

namespace handscan {
namespace {

TEST(DeBruijn, EveryCyclicWindowAppearsExactlyOnce) {
  for (auto [k, n] : {std::pair{2, 7}, std::pair{3, 4}, std::pair{3, 5}, std::pair{2, 3}}) {
    const auto seq = deBruijnSequence(k, n);
    ASSERT_EQ(seq.size(), static_cast<size_t>(std::pow(k, n)));
    std::set<std::vector<int>> windows;
    for (size_t i = 0; i < seq.size(); ++i) {
      std::vector<int> w;
      for (int j = 0; j < n; ++j)
        w.push_back(seq[(i + j) % seq.size()]);
      windows.insert(w);
    }
    EXPECT_EQ(windows.size(), seq.size()) << "k=" << k << " n=" << n;
  }
}

TEST(StripePattern, LocateFindsEveryWindowOfTheLinearPattern) {
  const StripePattern p;  // defaults: red/blue, window 7
  EXPECT_EQ(p.stripeCount(), 128 + 6);
  const int n = p.spec().window;
  for (int i = 0; i + n <= p.stripeCount(); ++i) {
    std::vector<int> code(p.symbols().begin() + i, p.symbols().begin() + i + n);
    EXPECT_EQ(p.locate(code), i);
  }
  EXPECT_EQ(p.locate(std::vector<int>{0, 1}), -1);  // wrong length
  EXPECT_EQ(p.locate(std::vector<int>(n, 5)), -1);  // not a symbol
}

TEST(StripePattern, ProfilePeaksAtStripeCentresWithTheirColour) {
  const StripePattern p;
  for (int i = 0; i < p.stripeCount(); ++i) {
    const auto c = p.rgb(p.stripeCenter(i));
    const auto want = StripePattern::symbolRgb(p.symbol(i));
    for (int k = 0; k < 3; ++k)
      EXPECT_FLOAT_EQ(c[k], want[k]);
    // Dark between stripes (duty < 1).
    const auto gap = p.rgb(p.stripeCenter(i) + 0.5 * p.spec().period);
    EXPECT_FLOAT_EQ(gap[0] + gap[1] + gap[2], 0.f);
  }
  const auto outside = p.rgb(-50);
  EXPECT_FLOAT_EQ(outside[0] + outside[2], 0.f);
}

TEST(StripePattern, RenderedImageMatchesTheProfile) {
  const StripePattern p;
  const cv::Mat img = p.render();
  ASSERT_EQ(img.cols, 1280);
  ASSERT_EQ(img.rows, 800);
  const int u = static_cast<int>(std::lround(p.stripeCenter(10)));
  const cv::Vec3b px = img.at<cv::Vec3b>(400, u);
  const auto c = p.rgb(u);
  EXPECT_NEAR(px[2], 255 * c[0], 0.6);  // BGR order
  EXPECT_NEAR(px[0], 255 * c[2], 0.6);
}

TEST(StripePattern, RejectsPatternsThatDoNotFit) {
  StripePatternSpec s;
  s.period = 20;  // 134 stripes × 20 px > 1280 px
  EXPECT_THROW(StripePattern{s}, std::invalid_argument);
  s = {};
  s.alphabet = 4;
  EXPECT_THROW(StripePattern{s}, std::invalid_argument);
}

}  // namespace
}  // namespace handscan
