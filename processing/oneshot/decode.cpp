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

// How the stripes lie in this camera: whether they run more along the image's rows than its
// columns (then the scan goes down the columns), and whether the projector's columns increase
// along the scan direction. From two light planes (projector columns 10 apart) met by the ray
// through the image centre, so it is the geometry's answer, not the image's: reading a run in
// both directions would let a short run match the pattern backwards by chance.
struct ScanGeometry {
  bool transposed = false;
  int direction = 1;  // +1: labels grow along the scan
};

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

ScanGeometry scanGeometry(const PinholeModel& camera, const PinholeModel& projector) {
  ScanGeometry g;
  const double col = projector.K(0, 2);
  const auto mid = intersectColumn(camera, camera.K(0, 2), camera.K(1, 2), projector, col);
  if (!mid) return g;
  const Eigen::Vector3d up = projector.R.transpose() * Eigen::Vector3d(0, 1, 0);
  const Eigen::Vector3d side = projector.R.transpose() * Eigen::Vector3d(1, 0, 0);
  const auto a = camera.project(*mid - 50 * up), b = camera.project(*mid + 50 * up);
  const auto c = camera.project(*mid), d = camera.project(*mid + 5 * side);
  if (!a || !b || !c || !d) return g;
  const Eigen::Vector2d along_stripe = *b - *a, across = *d - *c;
  g.transposed = std::abs(along_stripe.x()) > std::abs(along_stripe.y());
  g.direction = (g.transposed ? across.y() : across.x()) >= 0 ? 1 : -1;
  return g;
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
  const ScanGeometry geometry = scanGeometry(camera, projector);
  const bool transposed = geometry.transposed;
  const int cw = bayer ? width / 2 : width, ch = bayer ? height / 2 : height;
  const Cells c{
      data,      width * bytesPerPixel(format), transposed ? ch : cw, transposed ? cw : ch, bayer,
      transposed};
  const double beta = blueBalance(c);
  const int n = pattern.spec().window;
  std::vector<double> level(static_cast<size_t>(c.cells_x));
  std::vector<std::vector<StripeCentre>> rows(static_cast<size_t>(c.cells_y));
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
      // Each window the pattern knows names the run's offset there; consecutive windows that
      // name the same offset form a segment, labelled when it has min_votes windows. A missed
      // or spurious stripe, or an occlusion edge inside the run, breaks the windows around it:
      // the segments on either side keep their own labels, the stripes between get none.
      std::vector<int> offset(static_cast<size_t>(len - n + 1), INT32_MIN);
      std::vector<int> code(static_cast<size_t>(n));
      for (int j = 0; j + n <= len; ++j) {
        for (int k = 0; k < n; ++k)
          code[static_cast<size_t>(k)] = row[b + static_cast<size_t>(j + k)].colour;
        if (geometry.direction < 0) std::reverse(code.begin(), code.end());
        const int f = pattern.locate(code);
        if (f >= 0) offset[static_cast<size_t>(j)] = geometry.direction > 0 ? f - j : f + n - 1 + j;
      }
      bool any = false;
      for (int j = 0; j + n <= len;) {
        int e = j;
        while (e + n <= len && offset[static_cast<size_t>(e)] == offset[static_cast<size_t>(j)])
          ++e;
        const int off = offset[static_cast<size_t>(j)];
        if (off != INT32_MIN && e - j >= o.min_votes) {
          bool inside = true;
          for (int k = j; k < e + n - 1 && inside; ++k) {
            const int label = off + geometry.direction * k;
            inside = label >= 0 && label < pattern.stripeCount();
          }
          if (inside) {
            any = true;
            for (int k = j; k < e + n - 1; ++k)
              row[b + static_cast<size_t>(k)].label = off + geometry.direction * k;
          }
        }
        j = std::max(e, j + 1);
      }
      if (!any) return;
      ++out.runs_labelled;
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
    rows[static_cast<size_t>(cy)] = std::move(row);
  }

  // Stripe curves: a centre continues in the next scan line as the nearest centre of its colour
  // within a third of a period. Along a curve the label cannot change, so the labels its
  // decoded centres agree on (9 in 10) spread to the whole curve, into rows whose runs were too
  // short to decode (across a finger) or broken (by a marker); a curve whose labels disagree
  // loses them all.
  std::vector<std::pair<int, int>> id;  // (row, index) of each centre
  std::vector<std::vector<int>> index(rows.size());
  for (size_t y = 0; y < rows.size(); ++y)
    for (size_t k = 0; k < rows[y].size(); ++k) {
      index[y].push_back(static_cast<int>(id.size()));
      id.emplace_back(static_cast<int>(y), static_cast<int>(k));
    }
  std::vector<int> parent(id.size());
  for (size_t k = 0; k < parent.size(); ++k)
    parent[k] = static_cast<int>(k);
  auto find = [&](int a) {
    while (parent[static_cast<size_t>(a)] != a)
      a = parent[static_cast<size_t>(a)] =
          parent[static_cast<size_t>(parent[static_cast<size_t>(a)])];
    return a;
  };
  const double link = pattern.spec().period;  // camera px, generous: refined by colour + nearest
  for (size_t y = 0; y + 1 < rows.size(); ++y) {
    const auto& A = rows[y];
    const auto& B = rows[y + 1];
    size_t q = 0;
    for (size_t k = 0; k < A.size(); ++k) {
      while (q < B.size() && B[q].u < A[k].u - link / 3)
        ++q;
      int best = -1;
      double best_d = link / 3;
      for (size_t m = q; m < B.size() && B[m].u < A[k].u + link / 3; ++m)
        if (B[m].colour == A[k].colour && std::abs(B[m].u - A[k].u) < best_d)
          best_d = std::abs(B[m].u - A[k].u), best = static_cast<int>(m);
      if (best >= 0)
        parent[static_cast<size_t>(find(index[y][k]))] =
            find(index[y + 1][static_cast<size_t>(best)]);
    }
  }
  std::map<int, std::map<int, int>> curve_labels;
  for (size_t k = 0; k < id.size(); ++k) {
    const StripeCentre& c =
        rows[static_cast<size_t>(id[k].first)][static_cast<size_t>(id[k].second)];
    if (c.label >= 0) curve_labels[find(static_cast<int>(k))][c.label]++;
  }
  std::map<int, int> curve_label;
  for (const auto& [curve, labels] : curve_labels) {
    int total = 0, best = -1, best_n = 0;
    for (const auto& [l, cnt] : labels) {
      total += cnt;
      if (cnt > best_n) best_n = cnt, best = l;
    }
    curve_label[curve] = 10 * best_n >= 9 * total ? best : -1;
  }
  for (size_t k = 0; k < id.size(); ++k) {
    StripeCentre& c = rows[static_cast<size_t>(id[k].first)][static_cast<size_t>(id[k].second)];
    const auto it = curve_label.find(find(static_cast<int>(k)));
    c.label = it == curve_label.end() ? -1 : it->second;
  }

  // Every pixel between two neighbouring centres of a scan line whose labels follow each other:
  // its projector column by interpolation, then its 3-D point.
  const int along = transposed ? height : width, across = transposed ? width : height;
  for (size_t y = 0; y < rows.size(); ++y) {
    const auto& row = rows[y];
    for (size_t j = 0; j + 1 < row.size(); ++j) {
      const StripeCentre& p = row[j];
      const StripeCentre& q = row[j + 1];
      if (p.label < 0 || q.label != p.label + geometry.direction) continue;
      // Stripes squeezed closer than this (a surface seen at a grazing angle) are not resolved
      // on the 2×2 cells: their centres, and so the depth, are unreliable.
      if (q.u - p.u < o.min_spacing_px) continue;
      const double up = pattern.stripeCenter(p.label), uq = pattern.stripeCenter(q.label);
      const int cy = static_cast<int>(y);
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
  }
  for (auto& row : rows)
    for (auto s : row) {
      if (transposed) std::swap(s.u, s.v);
      out.centres.push_back(s);
    }
  return out;
}

}  // namespace handscan
