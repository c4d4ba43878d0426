// The one-shot projector pattern: vertical stripes whose colours follow a de Bruijn sequence
// B(k, n), so that any n consecutive stripes identify their position in the pattern.
// Shared by the simulator (what the projector casts) and the decoder (what to look for).
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <span>
#include <unordered_map>
#include <vector>

namespace handscan {

// The cyclic de Bruijn sequence B(k, n) of length k^n over symbols 0..k-1
// (the lexicographically least one, by the Lyndon-word construction).
std::vector<int> deBruijnSequence(int k, int n);

struct StripePatternSpec {
  int width = 1280;   // projector pixels
  int height = 800;   // projector pixels
  int alphabet = 2;   // 2: red, blue; 3: red, blue, magenta (red + blue)
  int window = 7;     // n: stripes needed to identify a position
  double period = 9;  // projector pixels between stripe centres
  double duty = 0.8;  // lit width of a stripe as a fraction of the period
};

// Immutable; safe to share between threads.
class StripePattern {
 public:
  explicit StripePattern(const StripePatternSpec& spec = {});

  const StripePatternSpec& spec() const { return spec_; }
  int stripeCount() const { return static_cast<int>(symbols_.size()); }
  int symbol(int stripe) const { return symbols_[stripe]; }
  const std::vector<int>& symbols() const { return symbols_; }
  // Projector column (pixels, continuous) of stripe i's centre.
  double stripeCenter(int stripe) const { return first_center_ + stripe * spec_.period; }
  // Linear RGB in [0, 1] at projector column u: a raised-cosine stripe profile.
  std::array<float, 3> rgb(double u) const;
  // Index of the first stripe of the window whose symbols are `code` (window() long), or -1.
  int locate(std::span<const int> code) const;
  // The image the projector shows (CV_8UC3, BGR as cv::imwrite expects).
  cv::Mat render() const;

  static std::array<float, 3> symbolRgb(int symbol);

 private:
  StripePatternSpec spec_;
  std::vector<int> symbols_;  // linear: every window of n consecutive stripes is unique
  double first_center_ = 0;
  std::unordered_map<long long, int> window_start_;
};

}  // namespace handscan
