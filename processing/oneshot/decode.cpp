#include "processing/oneshot/decode.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace handscan {
namespace {

// Cells of the image scanned along rows, or along columns when `transposed` (stripes that run
// more across the image than down it): x is the position along the scan line, y the line.
struct Cells {
  const uint8_t* data;
  int stride, cells_x, cells_y;
  bool bayer, transposed;
  const uint8_t* cell(int x, int y) const {
    if (transposed) std::swap(x, y);
    return bayer ? data + static_cast<size_t>(2 * y) * stride + 2 * x
                 : data + static_cast<size_t>(y) * stride + 3 * x;
  }
  int r(int x, int y) const { return cell(x, y)[0]; }
  int b(int x, int y) const { return bayer ? cell(x, y)[stride + 1] : cell(x, y)[2]; }
  int g(int x, int y) const {
    const uint8_t* p = cell(x, y);
    return bayer ? (p[1] + p[stride]) / 2 : p[1];
  }
};

// Whether the stripes run more along the image's rows than its columns: the image of a light
// plane (the projector's middle column) through two points 100 mm apart near the scene.
bool stripesAcrossRows(const PinholeModel& camera, const PinholeModel& projector) {
  const double col = projector.K(0, 2);
  const auto top = intersectColumn(camera, camera.K(0, 2), camera.K(1, 2), projector, col);
  if (!top) return false;
  const Eigen::Vector3d dir = projector.R.transpose() * Eigen::Vector3d(0, 1, 0);
  const auto a = camera.project(*top - 50 * dir), b = camera.project(*top + 50 * dir);
  if (!a || !b) return false;
  const Eigen::Vector2d d = *b - *a;
  return std::abs(d.x()) > std::abs(d.y());
}

// Blue stripes come back weaker than red from skin: scale blue so both peak alike (the ratio of
// the two channels' 95th percentiles where each dominates, on sampled rows).
double blueBalance(const Cells& c) {
  std::vector<int> rs, bs;
  for (int y = 0; y < c.cells_y; y += 8)
    for (int x = 0; x < c.cells_x; ++x) {
      const int r = c.r(x, y), b = c.b(x, y);
      if (r > b + 10) rs.push_back(r);
      if (b > r + 10) bs.push_back(b);
    }
  if (rs.size() < 50 || bs.size() < 50) return 1;
  auto p95 = [](std::vector<int>& v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() * 95 / 100),
                     v.end());
    return static_cast<double>(v[v.size() * 95 / 100]);
  };
  return std::clamp(p95(rs) / std::max(1.0, p95(bs)), 1.0, 4.0);
}

}  // namespace

std::optional<Eigen::Vector3d> intersectColumn(const PinholeModel& camera, double u, double v,
                                               const PinholeModel& projector, double column) {
  const Eigen::Vector3d C = camera.center();
  const Eigen::Vector3d d = camera.pixelRay(u, v);
  const Eigen::Vector3d a = projector.R * C + projector.t, b = projector.R * d;
  double row = projector.K(1, 2);  // the projector row the point lands on, refined below
  std::optional<Eigen::Vector3d> x;
  for (int iter = 0; iter < 4; ++iter) {
    const double yd = (row - projector.K(1, 2)) / projector.K(1, 1);
    const double xd = (column - projector.K(0, 2) - projector.K(0, 1) * yd) / projector.K(0, 0);
    const double xn = projector.undistort({xd, yd}).x();
    const double den = b.x() - xn * b.z();
    if (std::abs(den) < 1e-12) return std::nullopt;
    const double t = (xn * a.z() - a.x()) / den;
    if (t <= 0 || a.z() + t * b.z() <= 0) return std::nullopt;
    x = C + t * d;
    const auto p = projector.project(*x);
    if (!p) return std::nullopt;
    if (std::abs(p->y() - row) < 1e-4) break;
    row = p->y();
  }
  return x;
}

RangeImage decodeStripes(const uint8_t* data, int width, int height, PixelFormat format,
                         const PinholeModel& camera, const PinholeModel& projector,
                         const StripePattern& pattern, const DecodeOptions& o) {
  RangeImage out;
  out.depth = cv::Mat(height, width, CV_32F, cv::Scalar(NAN));
  out.projector = cv::Mat(height, width, CV_32F, cv::Scalar(NAN));
  const bool bayer = format == PixelFormat::kBayerRG8;
  const bool transposed = stripesAcrossRows(camera, projector);
  const int cw = bayer ? width / 2 : width, ch = bayer ? height / 2 : height;
  const Cells c{
      data,      width * bytesPerPixel(format), transposed ? ch : cw, transposed ? cw : ch, bayer,
      transposed};
  const double beta = blueBalance(c);
  const int n = pattern.spec().window;
  std::vector<double> level(static_cast<size_t>(c.cells_x));
  for (int cy = 0; cy < c.cells_y; ++cy) {
    // Stripe centres of this row: peaks of the stripe light that are not marker green.
    for (int x = 0; x < c.cells_x; ++x)
      level[static_cast<size_t>(x)] = std::max<double>(c.r(x, cy), beta * c.b(x, cy));
    std::vector<StripeCentre> row;
    for (int x = 1; x + 1 < c.cells_x; ++x) {
      const double l0 = level[static_cast<size_t>(x - 1)], l1 = level[static_cast<size_t>(x)],
                   l2 = level[static_cast<size_t>(x + 1)];
      if (l1 < o.min_level || l1 < l0 || l1 <= l2) continue;
      if (c.g(x, cy) > 0.6 * l1) continue;
      const bool red = c.r(x, cy) >= beta * c.b(x, cy);
      auto ch = [&](int xx) { return red ? c.r(xx, cy) : beta * c.b(xx, cy); };
      const double a = ch(x - 1), m = ch(x), z = ch(x + 1);
      const double den = a - 2 * m + z;
      const double delta = den < 0 ? std::clamp(0.5 * (a - z) / den, -0.5, 0.5) : 0;
      StripeCentre s;
      // Red sites sit at (2x, 2y) of a cell, blue ones at (2x + 1, 2y + 1). u runs along the
      // scan line, v across it; swapped into image coordinates when the row is stored.
      s.u = bayer ? 2 * (x + delta) + (red ? 0 : 1) : x + delta;
      s.v = bayer ? 2 * cy + (red ? 0 : 1) : cy;
      s.colour = red ? 0 : 1;
      s.level = static_cast<float>(l1);
      row.push_back(s);
    }
    // Runs of evenly spaced centres; a gap (missing stripe, shadow, occlusion edge) ends one.
    size_t begin = 0;
    auto decodeRun = [&](size_t b, size_t e) {
      const int len = static_cast<int>(e - b);
      if (len < n) return;
      ++out.runs;
      std::map<std::pair<int, int>, int> votes;  // (direction, offset) → windows
      std::vector<int> code(static_cast<size_t>(n));
      int windows = 0;
      for (int j = 0; j + n <= len; ++j) {
        ++windows;
        for (int k = 0; k < n; ++k)
          code[static_cast<size_t>(k)] = row[b + static_cast<size_t>(j + k)].colour;
        const int f = pattern.locate(code);
        if (f >= 0) votes[{1, f - j}]++;
        std::reverse(code.begin(), code.end());
        const int r = pattern.locate(code);
        if (r >= 0) votes[{-1, r + n - 1 + j}]++;
      }
      auto best = std::max_element(votes.begin(), votes.end(), [](const auto& x, const auto& y) {
        return x.second < y.second;
      });
      if (best == votes.end() || best->second < o.min_votes ||
          best->second < o.min_agreement * windows)
        return;
      const auto [dir, offset] = best->first;
      for (int j = 0; j < len; ++j) {
        const int label = offset + dir * j;
        if (label < 0 || label >= pattern.stripeCount()) return;
      }
      ++out.runs_labelled;
      for (int j = 0; j < len; ++j)
        row[b + static_cast<size_t>(j)].label = offset + dir * j;
      // Every pixel between two labelled centres: its projector column by interpolation.
      for (int j = 0; j + 1 < len; ++j) {
        const StripeCentre& p = row[b + static_cast<size_t>(j)];
        const StripeCentre& q = row[b + static_cast<size_t>(j + 1)];
        const double up = pattern.stripeCenter(p.label), uq = pattern.stripeCenter(q.label);
        const int along = transposed ? height : width, across = transposed ? width : height;
        for (int u = static_cast<int>(std::ceil(p.u));
             u <= static_cast<int>(std::floor(q.u)) && u < along; ++u)
          for (int v = bayer ? 2 * cy : cy; v <= (bayer ? 2 * cy + 1 : cy) && v < across; ++v) {
            const double col = up + (uq - up) * (u - p.u) / (q.u - p.u);
            const int px = transposed ? v : u, py = transposed ? u : v;
            const auto X = intersectColumn(camera, px, py, projector, col);
            if (!X) continue;
            out.projector.at<float>(py, px) = static_cast<float>(col);
            out.depth.at<float>(py, px) = static_cast<float>(camera.toCamera(*X).z());
          }
      }
    };
    for (size_t i = 1; i <= row.size(); ++i) {
      bool split = i == row.size();
      if (!split) {
        const double d = row[i].u - row[i - 1].u;
        const double dp = i >= 2 ? row[i - 1].u - row[i - 2].u : d;
        const double dn = i + 1 < row.size() ? row[i + 1].u - row[i].u : d;
        split = d > o.max_gap * std::min(dp, dn) || d * o.max_gap < std::max(dp, dn);
      }
      if (split) {
        decodeRun(begin, i);
        begin = i;
      }
    }
    for (auto& s : row)
      if (transposed) std::swap(s.u, s.v);
    out.centres.insert(out.centres.end(), row.begin(), row.end());
  }
  return out;
}

}  // namespace handscan
