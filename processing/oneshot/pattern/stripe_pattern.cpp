#include "processing/oneshot/pattern/stripe_pattern.h"

#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

namespace handscan {

std::vector<int> deBruijnSequence(int k, int n) {
  if (k < 2 || n < 1) throw std::invalid_argument("deBruijnSequence: need k >= 2 and n >= 1");
  std::vector<int> a(static_cast<size_t>(k * n), 0), seq;
  std::function<void(int, int)> db = [&](int t, int p) {
    if (t > n) {
      if (n % p == 0) seq.insert(seq.end(), a.begin() + 1, a.begin() + p + 1);
    } else {
      a[t] = a[t - p];
      db(t + 1, p);
      for (int j = a[t - p] + 1; j < k; ++j) {
        a[t] = j;
        db(t + 1, t);
      }
    }
  };
  db(1, 1);
  return seq;
}

namespace {
long long windowKey(std::span<const int> code, int k) {
  long long key = 0;
  for (int s : code)
    key = key * k + s;
  return key;
}
}  // namespace

StripePattern::StripePattern(const StripePatternSpec& spec) : spec_(spec) {
  if (spec.alphabet < 2 || spec.alphabet > 3)
    throw std::invalid_argument("pattern.alphabet: must be 2 or 3, got " +
                                std::to_string(spec.alphabet));
  if (spec.window < 2 || spec.window > 12)
    throw std::invalid_argument("pattern.window: must be 2..12, got " +
                                std::to_string(spec.window));
  if (!(spec.period >= 2)) throw std::invalid_argument("pattern.period: must be >= 2 px");
  if (!(spec.duty > 0 && spec.duty <= 1))
    throw std::invalid_argument("pattern.duty: must be in (0, 1]");
  symbols_ = deBruijnSequence(spec.alphabet, spec.window);
  // Linearise: append the first n-1 symbols so every cyclic window appears once, in order.
  symbols_.insert(symbols_.end(), symbols_.begin(), symbols_.begin() + spec.window - 1);
  const double span = (stripeCount() - 1) * spec.period;
  if (span + spec.period > spec.width)
    throw std::invalid_argument("pattern: " + std::to_string(stripeCount()) +
                                " stripes of period " + std::to_string(spec.period) +
                                " px do not fit " + std::to_string(spec.width) + " px");
  first_center_ = (spec.width - 1 - span) / 2.0;
  for (int i = 0; i + spec.window <= stripeCount(); ++i)
    window_start_[windowKey(std::span<const int>(symbols_).subspan(i, spec.window),
                            spec.alphabet)] = i;
}

std::array<float, 3> StripePattern::symbolRgb(int symbol) {
  switch (symbol) {
    case 0:
      return {1.f, 0.f, 0.f};
    case 1:
      return {0.f, 0.f, 1.f};
    default:
      return {1.f, 0.f, 1.f};
  }
}

std::array<float, 3> StripePattern::rgb(double u) const {
  const double x = (u - first_center_) / spec_.period;
  const int nearest = static_cast<int>(std::lround(x));
  if (nearest < 0 || nearest >= stripeCount()) return {0.f, 0.f, 0.f};
  const double d = (x - nearest) / spec_.duty;  // in stripe widths
  if (std::abs(d) >= 0.5) return {0.f, 0.f, 0.f};
  const float w = static_cast<float>(0.5 + 0.5 * std::cos(2 * M_PI * d));
  auto c = symbolRgb(symbols_[nearest]);
  return {c[0] * w, c[1] * w, c[2] * w};
}

int StripePattern::locate(std::span<const int> code) const {
  if (static_cast<int>(code.size()) != spec_.window) return -1;
  for (int s : code)
    if (s < 0 || s >= spec_.alphabet) return -1;
  auto it = window_start_.find(windowKey(code, spec_.alphabet));
  return it == window_start_.end() ? -1 : it->second;
}

cv::Mat StripePattern::render() const {
  cv::Mat row(1, spec_.width, CV_8UC3);
  for (int u = 0; u < spec_.width; ++u) {
    const auto c = rgb(u);
    row.at<cv::Vec3b>(0, u) = cv::Vec3b(static_cast<uchar>(std::lround(255 * c[2])),
                                        static_cast<uchar>(std::lround(255 * c[1])),
                                        static_cast<uchar>(std::lround(255 * c[0])));
  }
  cv::Mat img;
  cv::repeat(row, spec_.height, 1, img);
  return img;
}

}  // namespace handscan
