#include "processing/oneshot/decode.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>

#include "core/lens.h"

namespace handscan {
namespace {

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

struct Scratch {
  cv::Mat r, g, b, rt, gt, bt;
  std::vector<Node> nodes;
  std::vector<int> first;
  std::vector<float> level, smooth_s, slope;
  std::vector<uint8_t> starts;
  std::vector<int> curve_len, curve, succ, pred, out_total, out_best, in_best, in_total,
      curve_colour;
  std::vector<uint64_t> edges;
  std::vector<std::pair<int, float>> seq_votes;
  std::vector<float> grow_total;
};

// Blue stripes come back weaker than red from skin: scale blue so both peak alike (the ratio of
// the two channels' 95th percentiles where each dominates, on sampled lines).
double blueBalance(const cv::Mat& R, const cv::Mat& B) {
  std::vector<int> rs, bs;
  for (int y = 0; y < R.rows; y += 8) {
    const uint8_t* r = R.ptr<uint8_t>(y);
    const uint8_t* b = B.ptr<uint8_t>(y);
    for (int x = 0; x < R.cols; ++x) {
      if (r[x] > b[x] + 10) rs.push_back(r[x]);
      if (b[x] > r[x] + 10) bs.push_back(b[x]);
    }
  }
  if (rs.size() < 50 || bs.size() < 50) return 1;
  auto p95 = [](std::vector<int>& v) {
    const auto k = static_cast<std::ptrdiff_t>(v.size() * 95 / 100);
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return static_cast<double>(v[static_cast<size_t>(k)]);
  };
  return std::clamp(p95(rs) / std::max(1.0, p95(bs)), 1.0, 4.0);
}

// Savitzky–Golay quadratic smoothing weights for half-widths 2..4 (numerators, denominator).
const int kSg[3][9] = {
    {-3, 12, 17, 12, -3}, {-2, 3, 6, 7, 6, 3, -2}, {-21, 14, 39, 54, 59, 54, 39, 14, -21}};
const int kSgDen[3] = {35, 21, 231};

}  // namespace

void StripeDecoder::UndistortGrid::build(const PinholeModel& m, int grid_step) {
  step = grid_step;
  nx = (m.width + step - 1) / step + 2;
  ny = (m.height + step - 1) / step + 2;
  x.resize(static_cast<size_t>(nx * ny));
  y.resize(x.size());
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const Eigen::Vector2d n = m.normalised(i * step, j * step);
      x[static_cast<size_t>(j * nx + i)] = static_cast<float>(n.x());
      y[static_cast<size_t>(j * nx + i)] = static_cast<float>(n.y());
    }
}

void StripeDecoder::UndistortGrid::at(float u, float v, float* xn, float* yn) const {
  const float fu = u / static_cast<float>(step), fv = v / static_cast<float>(step);
  // (Truncation, not floor: below 0 both clamp to cell 0. floor is a library call on the
  // baseline x86-64 instruction set, and this runs for every span.)
  const int i = std::clamp(static_cast<int>(fu), 0, nx - 2);
  const int j = std::clamp(static_cast<int>(fv), 0, ny - 2);
  const float a = fu - static_cast<float>(i), b = fv - static_cast<float>(j);
  const size_t k = static_cast<size_t>(j * nx + i), kn = k + static_cast<size_t>(nx);
  *xn = (1 - b) * ((1 - a) * x[k] + a * x[k + 1]) + b * ((1 - a) * x[kn] + a * x[kn + 1]);
  *yn = (1 - b) * ((1 - a) * y[k] + a * y[k + 1]) + b * ((1 - a) * y[kn] + a * y[kn + 1]);
}

StripeDecoder::StripeDecoder(const PinholeModel& camera, const PinholeModel& projector,
                             const StripePattern& pattern, const DecodeOptions& options)
    : camera_(camera), projector_(projector), pattern_(pattern), o_(options) {
  // How the stripes lie in this camera: whether they run more along the image's rows than its
  // columns (then the scan goes down the columns), and whether the projector's columns increase
  // along the scan. From the light surface met by the ray through the image centre, so it is
  // the geometry's answer, not the image's.
  const double col = projector.K(0, 2);
  if (const auto mid = intersectColumn(camera, camera.K(0, 2), camera.K(1, 2), projector, col)) {
    const Eigen::Vector3d up = projector.R.row(1).transpose();
    const Eigen::Vector3d side = projector.R.row(0).transpose();
    const auto a = camera.project(*mid - 50 * up), b = camera.project(*mid + 50 * up);
    const auto c = camera.project(*mid), d = camera.project(*mid + 5 * side);
    if (a && b && c && d) {
      const Eigen::Vector2d along_stripe = *b - *a, across = *d - *c;
      transposed_ = std::abs(along_stripe.x()) > std::abs(along_stripe.y());
      direction_ = (transposed_ ? across.y() : across.x()) >= 0 ? 1 : -1;
    }
  }
  cam_grid_.build(camera, 8);
  proj_grid_.build(projector, 8);
  // x_p = R_p (R_c^T (x_c - t_c)) + t_p = A x_c + a
  const Eigen::Matrix3d A = projector.R * camera.R.transpose();
  A_ = A.cast<float>();
  a_ = (projector.t - A * camera.t).cast<float>();
}

float StripeDecoder::depthAt(float u, float v, float column, float* row, int iterations) const {
  float xn, yn;
  cam_grid_.at(u, v, &xn, &yn);
  return depthOnRay(xn, yn, column, row, iterations);
}

float StripeDecoder::depthOnRay(float xn, float yn, float column, float* row,
                                int iterations) const {
  const Eigen::Vector3f b = A_ * Eigen::Vector3f(xn, yn, 1);
  const float fy = static_cast<float>(projector_.K(1, 1)),
              cy = static_cast<float>(projector_.K(1, 2));
  const auto lens = LensDistortion<float>::from(projector_.dist);
  float z = NAN;
  for (int iter = 0; iter < iterations; ++iter) {
    float pxn, pyn;
    proj_grid_.at(column, *row, &pxn, &pyn);
    const float den = b.x() - pxn * b.z();
    if (std::abs(den) < 1e-9f) return NAN;
    z = (pxn * a_.z() - a_.x()) / den;
    const float pz = a_.z() + z * b.z();
    if (z <= 0 || pz <= 0) return NAN;
    // The projector row this point lands on, with the projector's distortion.
    const float x = (a_.x() + z * b.x()) / pz, y = (a_.y() + z * b.y()) / pz;
    float xd, yd;
    lens.apply(x, y, &xd, &yd);
    const float r = fy * yd + cy;
    const bool settled = std::abs(r - *row) < 0.25f;
    *row = r;
    if (settled) break;
  }
  return z;
}

RangeImage StripeDecoder::decode(const uint8_t* data, int width, int height,
                                 PixelFormat format) const {
  RangeImage out;
  decode(data, width, height, format, &out);
  return out;
}

void StripeDecoder::decode(const uint8_t* data, int width, int height, PixelFormat format,
                           RangeImage* result) const {
  RangeImage& out = *result;
  out.width = width;
  out.height = height;
  out.format = format;
  out.centres.clear();
  out.curves = out.curves_labelled = 0;
  const bool bayer = format == PixelFormat::kBayerRG8;
  if (!bayer && format != PixelFormat::kRGB8) {
    fill(&out);
    return;
  }
  const int stride = width * bytesPerPixel(format);

  // 1. Cell planes, then transposed so that a scan line is a row.
  const int cw = bayer ? width / 2 : width, ch = bayer ? height / 2 : height;
  // Scratch kept per thread: a streaming caller decodes many images of one size.
  thread_local Scratch scratch;
  cv::Mat& R = scratch.r;
  cv::Mat& G = scratch.g;
  cv::Mat& B = scratch.b;
  R.create(ch, cw, CV_8U);
  G.create(ch, cw, CV_8U);
  B.create(ch, cw, CV_8U);
  for (int y = 0; y < ch; ++y) {
    uint8_t* r = R.ptr<uint8_t>(y);
    uint8_t* g = G.ptr<uint8_t>(y);
    uint8_t* b = B.ptr<uint8_t>(y);
    if (bayer) {
      const uint8_t* p0 = data + static_cast<size_t>(2 * y) * static_cast<size_t>(stride);
      const uint8_t* p1 = p0 + stride;
      for (int x = 0; x < cw; ++x) {
        r[x] = p0[2 * x];
        g[x] = static_cast<uint8_t>((p0[2 * x + 1] + p1[2 * x]) >> 1);
        b[x] = p1[2 * x + 1];
      }
    } else {
      const uint8_t* p = data + static_cast<size_t>(y) * static_cast<size_t>(stride);
      for (int x = 0; x < cw; ++x) {
        r[x] = p[3 * x];
        g[x] = p[3 * x + 1];
        b[x] = p[3 * x + 2];
      }
    }
  }
  if (transposed_) {
    cv::transpose(R, scratch.rt);
    cv::transpose(G, scratch.gt);
    cv::transpose(B, scratch.bt);
    cv::swap(R, scratch.rt);
    cv::swap(G, scratch.gt);
    cv::swap(B, scratch.bt);
  }
  // Stripes run across the lines: averaging three neighbouring lines cuts the sensor noise
  // that would otherwise make spurious maxima on the stripes' flanks, without moving them.
  if (o_.line_smoothing) {
    cv::Mat& rs = scratch.rt;
    cv::Mat& bs = scratch.bt;
    cv::blur(R, rs, cv::Size(1, 3));
    cv::blur(B, bs, cv::Size(1, 3));
    cv::swap(R, rs);
    cv::swap(B, bs);
  }
  const float beta = static_cast<float>(blueBalance(R, B));
  const int lines = R.rows, along = R.cols;
  const float line_px = bayer ? 2.f : 1.f;  // pixels between lines
  const int n = pattern_.spec().window;
  const int dir = direction_;

  // 2–3. Stripe centres on each line.
  const float edge_level = static_cast<float>(o_.centre_edge_level);
  std::vector<Node>& nodes = scratch.nodes;
  nodes.clear();
  std::vector<int>& first = scratch.first;
  first.assign(static_cast<size_t>(lines) + 1, 0);
  std::vector<float>& level = scratch.level;
  level.resize(static_cast<size_t>(along));
  for (int y = 0; y < lines; ++y) {
    first[static_cast<size_t>(y)] = static_cast<int>(nodes.size());
    const uint8_t* r = R.ptr<uint8_t>(y);
    const uint8_t* g = G.ptr<uint8_t>(y);
    const uint8_t* b = B.ptr<uint8_t>(y);
    for (int x = 0; x < along; ++x)
      level[static_cast<size_t>(x)] = std::max<float>(r[x], beta * b[x]);
    bool marker = false;
    for (int x = 1; x + 1 < along; ++x) {
      const float l1 = level[static_cast<size_t>(x)];
      marker |= g[x] > o_.min_level && g[x] > l1;
      if (l1 < o_.min_level || l1 < level[static_cast<size_t>(x - 1)] ||
          l1 <= level[static_cast<size_t>(x + 1)])
        continue;
      if (g[x] > 0.6f * l1) continue;
      // A stripe stands out from the dark on both sides; a bump on a flank does not.
      float min_l = l1, min_r = l1;
      for (int k = 1; k <= 3; ++k) {
        if (x - k >= 0) min_l = std::min(min_l, level[static_cast<size_t>(x - k)]);
        if (x + k < along) min_r = std::min(min_r, level[static_cast<size_t>(x + k)]);
      }
      if (l1 - std::max(min_l, min_r) < o_.min_prominence) continue;
      const bool red = r[x] >= beta * b[x];
      const float a0 = red ? r[x - 1] : beta * b[x - 1], m = red ? r[x] : beta * b[x],
                  z0 = red ? r[x + 1] : beta * b[x + 1];
      const float den = a0 - 2 * m + z0;
      float delta = den < 0 ? std::clamp(0.5f * (a0 - z0) / den, -0.5f, 0.5f) : 0.f;
      float half = 0;
      if (edge_level > 0) {
        // The stripe is lit over most of its period: its top is flat, and the parabola through
        // the brightest three cells finds noise there. The midpoint of its two flanks, where
        // they cross edge_level between the dark beside it and the peak, is steadier.
        auto own = [&](int k) { return red ? static_cast<float>(r[k]) : beta * b[k]; };
        float floor_level = m;
        for (int k = std::max(0, x - 4); k <= std::min(along - 1, x + 4); ++k)
          floor_level = std::min(floor_level, own(k));
        const float cut = floor_level + edge_level * (m - floor_level);
        float xl = NAN, xr = NAN;
        for (int k = x - 1; k >= std::max(0, x - 5); --k)
          if (own(k) < cut) {
            xl = static_cast<float>(k) + (cut - own(k)) / std::max(1e-3f, own(k + 1) - own(k));
            break;
          }
        for (int k = x + 1; k <= std::min(along - 1, x + 5); ++k)
          if (own(k) < cut) {
            xr = static_cast<float>(k) - (cut - own(k)) / std::max(1e-3f, own(k - 1) - own(k));
            break;
          }
        if (std::isfinite(xl) && std::isfinite(xr)) {
          delta = std::clamp(0.5f * (xl + xr) - static_cast<float>(x), -1.f, 1.f);
          half = 0.5f * (xr - xl) * (bayer ? 2.f : 1.f);
        }
      }
      Node s{};
      s.flank_before = s.flank_after = half;
      // Red sites sit at (2x, 2y) of a cell, blue ones at (2x + 1, 2y + 1).
      s.s = bayer ? 2 * (static_cast<float>(x) + delta) + (red ? 0.f : 1.f)
                  : static_cast<float>(x) + delta;
      s.t = bayer ? 2.f * static_cast<float>(y) + (red ? 0.f : 1.f) : static_cast<float>(y);
      s.colour = red ? 0 : 1;
      s.level = l1;
      s.marker = marker;
      marker = false;
      s.next = s.prev = kNone;
      s.label = s.own_label = kNone;
      nodes.push_back(s);
    }
  }
  first[static_cast<size_t>(lines)] = static_cast<int>(nodes.size());

  // 4. Runs: break[i] when node i starts a new run on its line.
  std::vector<uint8_t>& starts = scratch.starts;
  starts.assign(nodes.size(), 0);
  for (int y = 0; y < lines; ++y) {
    const int b = first[static_cast<size_t>(y)], e = first[static_cast<size_t>(y) + 1];
    for (int i = b; i < e; ++i) {
      if (i == b) {
        starts[static_cast<size_t>(i)] = 1;
        continue;
      }
      const float d = nodes[static_cast<size_t>(i)].s - nodes[static_cast<size_t>(i - 1)].s;
      const float dp =
          i - 2 >= b ? nodes[static_cast<size_t>(i - 1)].s - nodes[static_cast<size_t>(i - 2)].s
                     : d;
      const float dn =
          i + 1 < e ? nodes[static_cast<size_t>(i + 1)].s - nodes[static_cast<size_t>(i)].s : d;
      starts[static_cast<size_t>(i)] =
          d > o_.max_gap * std::min(dp, dn) || d * o_.max_gap < std::max(dp, dn);
    }
  }

  // 5. Window votes along each run.
  std::vector<int> offset, code(static_cast<size_t>(n));
  auto vote = [&](Node& s, int label, float w) {
    if (s.own_label == kNone) {
      s.own_label = label, s.own_w = w;
    } else if (s.own_label == label) {
      s.own_w += w;
    } else if (w > s.own_w) {
      s.own_label = label, s.own_w = w - s.own_w;
    } else {
      s.own_w -= w;
    }
  };
  for (int y = 0; y < lines; ++y) {
    const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
    for (int b = lb; b < le;) {
      int e = b + 1;
      while (e < le && !starts[static_cast<size_t>(e)])
        ++e;
      const int len = e - b;
      if (len >= n) {
        offset.assign(static_cast<size_t>(len - n + 1), INT32_MIN);
        for (int j = 0; j + n <= len; ++j) {
          for (int k = 0; k < n; ++k)
            code[static_cast<size_t>(k)] = nodes[static_cast<size_t>(b + j + k)].colour;
          if (dir < 0) std::reverse(code.begin(), code.end());
          const int f = pattern_.locate(code);
          if (f >= 0) offset[static_cast<size_t>(j)] = dir > 0 ? f - j : f + n - 1 + j;
        }
        for (int j = 0; j + n <= len;) {
          int k = j;
          while (k + n <= len && offset[static_cast<size_t>(k)] == offset[static_cast<size_t>(j)])
            ++k;
          const int off = offset[static_cast<size_t>(j)];
          const int m = k - j;
          if (off != INT32_MIN) {
            // Each stripe counts the segment's windows that contain it: the stripes at a
            // segment's ends, which a chance match beyond an occlusion edge may have added,
            // weigh least.
            for (int q = j; q < k + n - 1; ++q) {
              const int label = off + dir * q;
              const int c = std::min(q, k - 1) - std::max(q - n + 1, j) + 1;
              if (label >= 0 && label < pattern_.stripeCount())
                vote(nodes[static_cast<size_t>(b + q)], label,
                     m >= 2 ? static_cast<float>(c) : 0.25f);
            }
          }
          j = std::max(k, j + 1);
        }
      }
      b = e;
    }
  }

  // 6. Stripe curves: mutual nearest same-colour centres on neighbouring lines, no kinks.
  auto spacing = [&](int i, int b, int e) {
    float d = 1e9f;
    if (i > b)
      d = std::min(d, nodes[static_cast<size_t>(i)].s - nodes[static_cast<size_t>(i - 1)].s);
    if (i + 1 < e)
      d = std::min(d, nodes[static_cast<size_t>(i + 1)].s - nodes[static_cast<size_t>(i)].s);
    return d;
  };
  auto nearest = [&](const Node& a, int b, int e, float tol) {
    int best = kNone;
    float best_d = tol;
    // Binary search for the first node with s >= a.s - tol.
    int lo = b, hi = e;
    while (lo < hi) {
      const int mid = (lo + hi) / 2;
      if (nodes[static_cast<size_t>(mid)].s < a.s - tol)
        lo = mid + 1;
      else
        hi = mid;
    }
    for (int m = lo; m < e && nodes[static_cast<size_t>(m)].s < a.s + tol; ++m) {
      const Node& c = nodes[static_cast<size_t>(m)];
      if (c.colour == a.colour && std::abs(c.s - a.s) < best_d)
        best_d = std::abs(c.s - a.s), best = m;
    }
    return best;
  };
  const float kink = static_cast<float>(o_.max_kink_px);
  for (int y = 0; y + 1 < lines; ++y) {
    const int ab = first[static_cast<size_t>(y)], ae = first[static_cast<size_t>(y) + 1];
    const int bb = ae, be = first[static_cast<size_t>(y) + 2];
    for (int i = ab; i < ae; ++i) {
      Node& a = nodes[static_cast<size_t>(i)];
      const float tol =
          0.4f * std::min(spacing(i, ab, ae), 3.f * static_cast<float>(o_.min_spacing_px));
      const int j = nearest(a, bb, be, tol);
      if (j == kNone) continue;
      Node& c = nodes[static_cast<size_t>(j)];
      const float tol_c =
          0.4f * std::min(spacing(j, bb, be), 3.f * static_cast<float>(o_.min_spacing_px));
      if (nearest(c, ab, ae, tol_c) != i) continue;
      // The curve's direction over its last (up to) three steps predicts where it goes on.
      if (a.prev != kNone) {
        int back = i, steps = 0;
        while (steps < 3 && nodes[static_cast<size_t>(back)].prev != kNone)
          back = nodes[static_cast<size_t>(back)].prev, ++steps;
        const float per_step =
            (a.s - nodes[static_cast<size_t>(back)].s) / static_cast<float>(steps);
        if (std::abs(c.s - (a.s + per_step)) > kink) continue;
      }
      // Nor where the gap to a neighbouring stripe jumps: the curve would run off one surface
      // onto another behind or in front of it (an occlusion edge the stripes cross smoothly).
      auto gap = [&](int k, int b, int e, int side) {
        const int m = k + side;
        if (m < b || m >= e || starts[static_cast<size_t>(side > 0 ? m : k)]) return 0.f;
        return std::abs(nodes[static_cast<size_t>(m)].s - nodes[static_cast<size_t>(k)].s);
      };
      // (Only where the neighbours on that side are one stripe on both lines: a neighbour
      // missed on one line changes the gap without a jump.)
      bool jump = false;
      for (int side : {-1, 1}) {
        const float ga = gap(i, ab, ae, side), gc = gap(j, bb, be, side);
        if (ga <= 0 || gc <= 0) continue;
        const Node& na = nodes[static_cast<size_t>(i + side)];
        const Node& nc = nodes[static_cast<size_t>(j + side)];
        if (na.colour != nc.colour || std::abs(na.s - nc.s) > tol) continue;
        if (std::abs(ga - gc) > o_.max_gap_change * std::min(ga, gc)) jump = true;
      }
      if (jump) continue;
      a.next = j;
      c.prev = i;
    }
  }

  // A stripe missed over a few lines (under a marker, in a dim patch) would break its curve.
  // A curve's end continues to a curve's start up to max_line_gap lines on, of its colour, when
  // a neighbouring curve runs through the gap beside both: the end's offset from that
  // neighbour predicts where the stripe comes back, and the start must be next to it there.
  // Twice: a neighbour's own gap, bridged on the first pass, lets the second see past it.
  auto lineOf = [&](int k) { return static_cast<int>(nodes[static_cast<size_t>(k)].t / line_px); };
  for (int pass = 0; pass < 2; ++pass)
    for (int y = 0; y + 2 < lines; ++y) {
      const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
      for (int i = lb; i < le; ++i) {
        Node& a = nodes[static_cast<size_t>(i)];
        if (a.next != kNone) continue;
        // Between two neighbours that both run through: where it sat between them.
        if (i > lb && i + 1 < le) {
          int l = i - 1, r = i + 1;
          const float frac = (a.s - nodes[static_cast<size_t>(l)].s) /
                             (nodes[static_cast<size_t>(r)].s - nodes[static_cast<size_t>(l)].s);
          for (int d = 1; d <= o_.max_line_gap + 1; ++d) {
            // Each neighbour steps to line y + d (a chain may skip a line it was bridged over).
            for (int* x : {&l, &r}) {
              const int nx = nodes[static_cast<size_t>(*x)].next;
              if (nx != kNone && lineOf(nx) == y + d) *x = nx;
            }
            if (lineOf(l) < y + d - 2 || lineOf(r) < y + d - 2) break;  // a neighbour ended
            if (d < 2 || lineOf(l) != y + d || lineOf(r) != y + d || r - l != 2) continue;
            Node& c = nodes[static_cast<size_t>(l + 1)];
            const float f = (c.s - nodes[static_cast<size_t>(l)].s) /
                            (nodes[static_cast<size_t>(r)].s - nodes[static_cast<size_t>(l)].s);
            if (c.prev != kNone || c.colour != a.colour || std::abs(f - frac) > 0.1f) continue;
            a.next = l + 1;
            c.prev = i;
            break;
          }
        }
        for (int side : {-1, 1})
          for (int k = 1; k <= 3 && a.next == kNone; ++k) {
            // The k-th neighbour on this side, within the same run.
            const int nb = i + side * k;
            if (nb < lb || nb >= le) break;
            const float offset = a.s - nodes[static_cast<size_t>(nb)].s;
            const float tol = 0.15f * std::abs(offset) / static_cast<float>(k);
            int m = nb;
            for (int d = 1; d <= o_.max_line_gap + 1 && y + d < lines; ++d) {
              const int nx = nodes[static_cast<size_t>(m)].next;
              if (nx != kNone && lineOf(nx) == y + d) m = nx;
              if (lineOf(m) < y + d - 2) break;  // the neighbour ended
              if (d < 2 || lineOf(m) != y + d) continue;
              // The neighbour at line y + d, and the centre k places beside it, towards a.
              const int j = m - side * k;
              const int b = first[static_cast<size_t>(y + d)],
                        e = first[static_cast<size_t>(y + d) + 1];
              if (j < b || j >= e) continue;
              Node& c = nodes[static_cast<size_t>(j)];
              if (c.prev != kNone || c.colour != a.colour ||
                  std::abs(c.s - (nodes[static_cast<size_t>(m)].s + offset)) > tol)
                continue;
              a.next = j;
              c.prev = i;
              break;
            }
          }
      }
    }

  // Curves, numbered; and the curves side by side: the curve after each one along the scan,
  // where the lines crossing both agree (at least 3 of them, 4 in 5 of those leaving it), and it
  // is the one before in return. Chained, these are sequences of stripes across the surface
  // that no single line need cross in full (along a finger that lies oblique to the lines).
  std::vector<int>& curve = scratch.curve;
  curve.assign(nodes.size(), kNone);
  int curves = 0;
  for (size_t h = 0; h < nodes.size(); ++h) {
    if (nodes[h].prev != kNone) continue;
    for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next)
      curve[static_cast<size_t>(i)] = curves;
    ++curves;
  }
  out.curves = curves;
  // Fragments (curves of a few centres: noise, a stripe's broken end) are stepped over when
  // the curves on either side are one stripe apart, so that they do not break the sequence.
  std::vector<int>& curve_len = scratch.curve_len;
  curve_len.assign(static_cast<size_t>(curves), 0);
  for (size_t i = 0; i < nodes.size(); ++i)
    ++curve_len[static_cast<size_t>(curve[i])];
  std::vector<uint64_t>& edges = scratch.edges;
  edges.clear();
  std::vector<int> longs;
  std::vector<float> gaps;
  for (int y = 0; y < lines; ++y) {
    longs.clear();
    for (int i = first[static_cast<size_t>(y)]; i < first[static_cast<size_t>(y) + 1]; ++i)
      if (curve_len[static_cast<size_t>(curve[static_cast<size_t>(i)])] >= o_.min_curve_length)
        longs.push_back(i);
    if (longs.size() < 2) continue;
    gaps.clear();
    for (size_t k = 1; k < longs.size(); ++k)
      gaps.push_back(nodes[static_cast<size_t>(longs[k])].s -
                     nodes[static_cast<size_t>(longs[k - 1])].s);
    for (size_t k = 1; k < longs.size(); ++k) {
      const int a = longs[k - 1], c = longs[k];
      const float g = gaps[k - 1];
      // The gaps beside it say what one stripe's gap is here: a missed stripe doubles it, a
      // spurious one halves it. (Looser than the runs' rule: on a finger seen obliquely the
      // gaps vary fast, and the sequences have their own checks.)
      const float gp = k >= 2 ? gaps[k - 2] : g, gn = k < gaps.size() ? gaps[k] : g;
      const float seq_gap = static_cast<float>(o_.max_sequence_gap);
      if (!(g < seq_gap * std::min(gp, gn) && g * seq_gap > std::max(gp, gn))) continue;
      edges.push_back(static_cast<uint64_t>(curve[static_cast<size_t>(a)]) << 32 |
                      static_cast<uint32_t>(curve[static_cast<size_t>(c)]));
    }
  }
  std::sort(edges.begin(), edges.end());
  // The pairs seen on at least two lines, per curve (edges are sorted by the first curve).
  std::vector<int>& succ = scratch.succ;
  std::vector<int>& pred = scratch.pred;
  std::vector<int>& begin = scratch.out_total;  // CSR: pairs of curve a at [begin[a], begin[a+1])
  std::vector<int>& to = scratch.out_best;
  std::vector<int>& count = scratch.in_best;
  to.clear();
  count.clear();
  begin.assign(static_cast<size_t>(curves) + 1, 0);
  for (size_t e = 0; e < edges.size();) {
    size_t f = e;
    while (f < edges.size() && edges[f] == edges[e])
      ++f;
    if (f - e >= 2) {
      ++begin[static_cast<size_t>(edges[e] >> 32) + 1];
      to.push_back(static_cast<int>(edges[e] & 0xffffffffu));
      count.push_back(static_cast<int>(f - e));
    }
    e = f;
  }
  for (int c = 0; c < curves; ++c)
    begin[static_cast<size_t>(c) + 1] += begin[static_cast<size_t>(c)];
  auto follows = [&](int x, int y) {  // y among x's successors
    for (int k = begin[static_cast<size_t>(x)]; k < begin[static_cast<size_t>(x) + 1]; ++k)
      if (to[static_cast<size_t>(k)] == y) return true;
    return false;
  };
  // A stripe missed on some lines (dim, partly under a marker) leaves both "A, B, C" and "A, C":
  // A → C is a shortcut past B and does not count. What is left must be one successor, with
  // most of the lines leaving A, and A the only curve left before it.
  succ.assign(static_cast<size_t>(curves), kNone);
  pred.assign(static_cast<size_t>(curves), kNone);
  std::vector<int>& preds = scratch.in_total;
  preds.assign(static_cast<size_t>(curves), 0);
  for (int x = 0; x < curves; ++x) {
    int only = kNone, n_left = 0, lines_out = 0, lines_only = 0;
    for (int k = begin[static_cast<size_t>(x)]; k < begin[static_cast<size_t>(x) + 1]; ++k) {
      const int y = to[static_cast<size_t>(k)];
      lines_out += count[static_cast<size_t>(k)];
      bool shortcut = false;
      for (int q = begin[static_cast<size_t>(x)];
           q < begin[static_cast<size_t>(x) + 1] && !shortcut; ++q)
        shortcut = q != k && follows(to[static_cast<size_t>(q)], y);
      if (shortcut) continue;
      ++n_left;
      only = y;
      lines_only = count[static_cast<size_t>(k)];
    }
    if (n_left == 1 && lines_only >= 3 && 2 * lines_only >= lines_out) {
      succ[static_cast<size_t>(x)] = only;
      ++preds[static_cast<size_t>(only)];
    }
  }
  for (int x = 0; x < curves; ++x) {
    const int y = succ[static_cast<size_t>(x)];
    if (y == kNone) continue;
    if (preds[static_cast<size_t>(y)] != 1)
      succ[static_cast<size_t>(x)] = kNone;
    else
      pred[static_cast<size_t>(y)] = x;
  }
  // Each curve's colour, from its first centre.
  std::vector<int>& curve_colour = scratch.curve_colour;
  curve_colour.assign(static_cast<size_t>(curves), 0);
  for (size_t i = 0; i < nodes.size(); ++i)
    curve_colour[static_cast<size_t>(curve[i])] = nodes[i].colour;
  // Windows along each sequence vote like windows along a line, once per curve (each weighs as
  // much as the lines that saw the pair on average: the curve's share of them).
  std::vector<std::pair<int, float>>& seq_votes = scratch.seq_votes;  // per curve
  seq_votes.assign(static_cast<size_t>(curves), {kNone, 0.f});
  std::vector<int> seq;
  for (int h = 0; h < curves; ++h) {
    if (pred[static_cast<size_t>(h)] != kNone) continue;
    seq.clear();
    for (int c = h; c != kNone && seq.size() < 100000; c = succ[static_cast<size_t>(c)])
      seq.push_back(c);
    const int len = static_cast<int>(seq.size());
    if (len < n) continue;
    offset.assign(static_cast<size_t>(len - n + 1), INT32_MIN);
    for (int j = 0; j + n <= len; ++j) {
      for (int k = 0; k < n; ++k)
        code[static_cast<size_t>(k)] =
            curve_colour[static_cast<size_t>(seq[static_cast<size_t>(j + k)])];
      if (dir < 0) std::reverse(code.begin(), code.end());
      const int f = pattern_.locate(code);
      if (f >= 0) offset[static_cast<size_t>(j)] = dir > 0 ? f - j : f + n - 1 + j;
    }
    for (int j = 0; j + n <= len;) {
      int k = j;
      while (k + n <= len && offset[static_cast<size_t>(k)] == offset[static_cast<size_t>(j)])
        ++k;
      const int off = offset[static_cast<size_t>(j)];
      const int m = k - j;
      if (off != INT32_MIN && m >= 2)
        for (int q = j; q < k + n - 1; ++q) {
          const int label = off + dir * q;
          const int c = std::min(q, k - 1) - std::max(q - n + 1, j) + 1;
          auto& v = seq_votes[static_cast<size_t>(seq[static_cast<size_t>(q)])];
          if (label >= 0 && label < pattern_.stripeCount() && c > v.second)
            v = {label, static_cast<float>(c)};
        }
      j = std::max(k, j + 1);
    }
  }

  // The curves' labels: the lines' votes and the sequence's.
  std::vector<std::pair<int, float>> votes;
  for (size_t h = 0; h < nodes.size(); ++h) {
    if (nodes[h].prev != kNone) continue;  // not a curve's first centre
    votes.clear();
    float total = 0;
    int length = 0;
    for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next) {
      ++length;
      const Node& s = nodes[static_cast<size_t>(i)];
      if (s.own_label == kNone || s.own_w <= 0) continue;
      total += s.own_w;
      auto it = std::find_if(votes.begin(), votes.end(),
                             [&](const auto& v) { return v.first == s.own_label; });
      if (it == votes.end())
        votes.emplace_back(s.own_label, s.own_w);
      else
        it->second += s.own_w;
    }
    const auto& sv = seq_votes[static_cast<size_t>(curve[h])];
    if (sv.first != kNone) {
      // Worth the windows that contain it, on every line of the curve: a sequence stands for
      // the lines that crossed its curves side by side.
      const float w = sv.second * static_cast<float>(std::max(1, length / 4));
      total += w;
      auto it = std::find_if(votes.begin(), votes.end(),
                             [&](const auto& v) { return v.first == sv.first; });
      if (it == votes.end())
        votes.emplace_back(sv.first, w);
      else
        it->second += w;
    }
    int label = kNone;
    float best = 0;
    for (const auto& [l, w] : votes)
      if (w > best) best = w, label = l;
    const bool accepted = label != kNone && best >= o_.min_curve_votes &&
                          best >= o_.min_agreement * total &&
                          pattern_.symbol(label) == nodes[h].colour;
    out.curves_labelled += accepted;
    for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next) {
      Node& s = nodes[static_cast<size_t>(i)];
      if (accepted) {
        const bool contradicted = s.own_label != kNone && s.own_label != label && s.own_w >= 1;
        s.label = contradicted ? kNone : label;
        s.agreement = best / total;
      } else if (s.own_w >= 4 && pattern_.symbol(s.own_label) == s.colour) {
        s.label = s.own_label;  // a long segment of its own line
      }
    }
  }

  // Growth: an unlabelled curve beside labelled ones takes the label that its neighbours on
  // the lines crossing both imply, when its colour is that label's and the lines agree (at least
  // min_curve_votes of them, min_agreement of its votes). A few rounds reach across a surface
  // whose own windows were too short or broken (a finger's sides, around a marker).
  std::vector<std::pair<int, float>>& grow = scratch.seq_votes;  // per curve: (label, weight)
  std::vector<float>& grow_total = scratch.grow_total;
  for (int round = 0; round < o_.growth_rounds; ++round) {
    grow.assign(static_cast<size_t>(curves), {kNone, 0.f});
    grow_total.assign(static_cast<size_t>(curves), 0.f);
    auto offer = [&](const Node& from, int to_index, int label) {
      const Node& to = nodes[static_cast<size_t>(to_index)];
      if (to.label != kNone || label < 0 || label >= pattern_.stripeCount()) return;
      const size_t c = static_cast<size_t>(curve[static_cast<size_t>(to_index)]);
      grow_total[c] += 1;
      if (pattern_.symbol(label) != to.colour) return;
      auto& g = grow[c];
      // Two-candidate majority: the label most offered keeps the lead.
      if (g.first == label)
        g.second += 1;
      else if (g.second <= 0)
        g = {label, 1.f};
      else
        g.second -= 1;
      (void)from;
    };
    for (int y = 0; y < lines; ++y)
      for (int i = first[static_cast<size_t>(y)] + 1; i < first[static_cast<size_t>(y) + 1]; ++i) {
        if (starts[static_cast<size_t>(i)]) continue;
        const Node& a = nodes[static_cast<size_t>(i - 1)];
        const Node& b = nodes[static_cast<size_t>(i)];
        if (a.label != kNone && b.label == kNone) offer(a, i, a.label + dir);
        if (b.label != kNone && a.label == kNone) offer(b, i - 1, b.label - dir);
      }
    bool grew = false;
    for (size_t h = 0; h < nodes.size(); ++h) {
      if (nodes[h].prev != kNone) continue;
      const size_t c = static_cast<size_t>(curve[h]);
      const auto& g = grow[c];
      if (g.first == kNone || g.second < o_.growth_votes ||
          g.second < o_.growth_agreement * grow_total[c])

        continue;
      for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next) {
        Node& s = nodes[static_cast<size_t>(i)];
        const bool contradicted = s.own_label != kNone && s.own_label != g.first && s.own_w >= 1;
        if (s.label == kNone && !contradicted) {
          s.label = g.first;
          s.agreement = g.second / grow_total[c];
          grew = true;
        }
      }
      ++out.curves_labelled;
    }
    if (!grew) break;
  }

  // 7. Lines check the curves: a short group of consecutive labels next to a disagreeing one
  // loses its labels.
  for (int y = 0; y < lines; ++y) {
    const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
    std::vector<std::pair<int, int>> groups;  // [b, e) of consecutive labels
    for (int i = lb; i < le;) {
      if (nodes[static_cast<size_t>(i)].label == kNone) {
        ++i;
        continue;
      }
      int e = i + 1;
      while (e < le && !starts[static_cast<size_t>(e)] &&
             nodes[static_cast<size_t>(e)].label == nodes[static_cast<size_t>(e - 1)].label + dir)
        ++e;
      groups.emplace_back(i, e);
      i = e;
    }
    std::vector<uint8_t> drop(groups.size(), 0);
    for (size_t g = 0; g < groups.size(); ++g) {
      const int size = groups[g].second - groups[g].first;
      if (size >= n) continue;
      // Neighbouring group in the same run, touching this one.
      auto touching = [&](size_t h) {
        const bool before = h < g;
        const int edge = before ? groups[h].second : groups[h].first;
        const int mine = before ? groups[g].first : groups[g].second;
        if (edge != mine) return false;
        return !starts[static_cast<size_t>(before ? mine : edge)];
      };
      for (size_t h : {g - 1, g + 1})
        if (h < groups.size() && touching(h) && groups[h].second - groups[h].first >= size)
          drop[g] = 1;
    }
    for (size_t g = 0; g < groups.size(); ++g)
      if (drop[g])
        for (int i = groups[g].first; i < groups[g].second; ++i)
          nodes[static_cast<size_t>(i)].label = kNone;
  }

  // 8. Smooth positions along the curves; slopes from the same fit.
  std::vector<float>& smooth_s = scratch.smooth_s;
  std::vector<float>& slope = scratch.slope;
  smooth_s.resize(nodes.size());
  slope.assign(nodes.size(), 0.f);
  std::vector<int> win;
  for (size_t i = 0; i < nodes.size(); ++i) {
    const Node& s = nodes[i];
    smooth_s[i] = s.s;
    if (s.label == kNone) continue;
    // Up to smooth_lines same-label neighbours on each side, symmetric.
    int back = 0, fwd = 0;
    int p = static_cast<int>(i), q = static_cast<int>(i);
    const int hmax = std::clamp(o_.smooth_lines, 0, 4);
    // (only along consecutive lines: a bridged gap ends the window)
    auto adjacent = [&](int from, int to) {
      return to != kNone && nodes[static_cast<size_t>(to)].label == s.label &&
             std::abs(
                 std::abs(nodes[static_cast<size_t>(to)].t - nodes[static_cast<size_t>(from)].t) -
                 line_px) < 0.5f;
    };
    while (back < hmax && adjacent(p, nodes[static_cast<size_t>(p)].prev))
      p = nodes[static_cast<size_t>(p)].prev, ++back;
    while (fwd < hmax && adjacent(q, nodes[static_cast<size_t>(q)].next))
      q = nodes[static_cast<size_t>(q)].next, ++fwd;
    const int h = std::min(back, fwd);
    if (h == 0) {
      if (back > 0 || fwd > 0) {
        const Node& a = nodes[static_cast<size_t>(back > 0 ? nodes[i].prev : static_cast<int>(i))];
        const Node& c = nodes[static_cast<size_t>(fwd > 0 ? nodes[i].next : static_cast<int>(i))];
        slope[i] = (c.s - a.s) / (c.t - a.t);
      }
      continue;
    }
    win.clear();
    p = static_cast<int>(i);
    for (int k = 0; k < h; ++k)
      p = nodes[static_cast<size_t>(p)].prev;
    for (int k = 0; k <= 2 * h; ++k, p = nodes[static_cast<size_t>(p)].next)
      win.push_back(p);
    float d1 = 0, d2 = 0;
    for (int k = -h; k <= h; ++k) {
      const float sk = nodes[static_cast<size_t>(win[static_cast<size_t>(k + h)])].s;
      d1 += static_cast<float>(k) * sk;
      d2 += static_cast<float>(k * k);
    }
    slope[i] = d1 / d2 / line_px;
    if (h >= 2) {
      float acc = 0;
      for (int k = 0; k <= 2 * h; ++k)
        acc += static_cast<float>(kSg[h - 2][k]) *
               nodes[static_cast<size_t>(win[static_cast<size_t>(k)])].s;
      smooth_s[i] = acc / static_cast<float>(kSgDen[h - 2]);
    }
  }
  for (size_t i = 0; i < nodes.size(); ++i) {
    // The flanks stay where they were measured.
    Node& m = nodes[i];
    if (m.flank_after > 0) {
      m.flank_before = std::max(0.f, m.flank_before + smooth_s[i] - m.s);
      m.flank_after = std::max(0.f, m.flank_after - smooth_s[i] + m.s);
    }
    m.s = smooth_s[i];
    m.slope = slope[i];
  }

  out.centres.reserve(nodes.size());
  for (const Node& s : nodes) {
    StripeCentre c;
    c.u = transposed_ ? s.t : s.s;
    c.v = transposed_ ? s.s : s.t;
    c.slope = s.slope;
    c.colour = s.colour;
    c.level = s.level;
    c.marker_before = s.marker;
    c.label = s.label;
    c.agreement = s.agreement;
    c.line = static_cast<int>(s.t / line_px);
    c.curve = curve[static_cast<size_t>(&s - nodes.data())];
    c.flank_before = s.flank_before;
    c.flank_after = s.flank_after;
    out.centres.push_back(c);
  }
  fill(&out);
}

void StripeDecoder::fill(RangeImage* result) const {
  RangeImage& out = *result;
  const int width = out.width, height = out.height;
  auto reset = [&](cv::Mat& m, int type, float value) {
    m.create(height, width, type);
    if (type == CV_32F)
      std::fill_n(m.ptr<float>(), m.total(), value);
    else
      std::memset(m.data, 0, m.total());
  };
  reset(out.depth, CV_32F, NAN);
  reset(out.confidence, CV_8U, 0);
  if (o_.curve_map) {
    out.curve.create(height, width, CV_16U);
    out.curve.setTo(0);
  } else {
    out.curve.release();
  }
  if (o_.projector_map)
    reset(out.projector, CV_32F, NAN);
  else
    out.projector.release();
  const bool bayer = out.format == PixelFormat::kBayerRG8;
  const int dir = direction_;
  // The centres back in scan coordinates, and where each line's begin.
  thread_local std::vector<Node> nodes;
  thread_local std::vector<int> first;
  nodes.clear();
  int lines = 0;
  for (const StripeCentre& c : out.centres) {
    Node s{};
    s.s = transposed_ ? c.v : c.u;
    s.t = transposed_ ? c.u : c.v;
    s.slope = c.slope;
    s.level = c.level;
    s.colour = c.colour;
    s.marker = c.marker_before;
    s.label = c.label;
    s.agreement = c.agreement;
    s.curve = c.curve;
    s.flank_before = c.flank_before;
    s.flank_after = c.flank_after;
    nodes.push_back(s);
    lines = std::max(lines, c.line + 1);
  }
  first.assign(static_cast<size_t>(lines) + 1, 0);
  for (const StripeCentre& c : out.centres)
    ++first[static_cast<size_t>(c.line) + 1];
  for (int y = 0; y < lines; ++y)
    first[static_cast<size_t>(y) + 1] += first[static_cast<size_t>(y)];

  // 9. Pixels between neighbouring centres with consecutive labels, or across up to two
  // stripes that were not found (under a marker, in noise) when the spacing says so.
  const int rows_per_line = bayer ? 2 : 1;
  const int along_px = transposed_ ? height : width, across_px = transposed_ ? width : height;
  const float tan_slope = static_cast<float>(std::tan(o_.max_slope_deg * M_PI / 180));
  const float f_cam = static_cast<float>(camera_.K(0, 0));
  const float A00 = A_(0, 0), A01 = A_(0, 1), A02 = A_(0, 2), A20 = A_(2, 0), A21 = A_(2, 1),
              A22 = A_(2, 2);
  // The pixels of the span from p to q, `steps` stripes apart, on the rows of line y; or, with
  // `beyond` -1 / +1, the `reach` pixels before p / after q, on the same stripe-to-column map.
  // Whether any pixel was filled.
  auto fillSpan = [&](const Node& p, const Node& q, int steps, float& row, bool& row_known, int y,
                      int beyond = 0, float reach = 0) {
    bool filled = false;
    const float cp = static_cast<float>(pattern_.stripeCenter(p.label)),
                cq = static_cast<float>(pattern_.stripeCenter(q.label));
    const float conf_level = std::min(1.f, std::min(p.level, q.level) / 160.f);
    // (Half beyond a run's end: a depth extrapolated from the span inside.)
    const uint8_t conf =
        static_cast<uint8_t>(std::clamp(255.f * conf_level * std::min(p.agreement, q.agreement) /
                                            static_cast<float>(steps * (beyond != 0 ? 2 : 1)),
                                        1.f, 255.f));
    for (int r = 0; r < rows_per_line; ++r) {
      const int t = rows_per_line * y + r;
      if (t >= across_px) break;
      const float sp = p.s + p.slope * (static_cast<float>(t) - p.t);
      const float sq = q.s + q.slope * (static_cast<float>(t) - q.t);
      // Stripes squeezed closer than this (a surface seen at a grazing angle) are not
      // resolved on the 2×2 cells: their centres, and so the depth, are unreliable.
      if (sq - sp < static_cast<float>(steps * o_.min_spacing_px)) continue;
      const float lo = beyond < 0 ? sp - reach : beyond > 0 ? sq : sp;
      const float hi = beyond < 0 ? sp : beyond > 0 ? sq + reach : sq;
      const int s0 = std::max(0, static_cast<int>(std::ceil(lo)));
      const int s1 = std::min(along_px, static_cast<int>(std::ceil(hi)));
      if (s1 <= s0) continue;
      // Exact at both ends of the span; in between, the camera ray, the projector row and
      // the column's light surface vary smoothly: interpolated.
      const float ft = static_cast<float>(t);
      auto column = [&](int s_) {
        return cp + (cq - cp) * (static_cast<float>(s_) - sp) / (sq - sp);
      };
      const int sa = s0, sb = std::max(s0, s1 - 1);
      float xa, ya, xb, yb, pa, pb, unused;
      const float ca = column(sa), cb = column(sb);
      cam_grid_.at(transposed_ ? ft : static_cast<float>(sa),
                   transposed_ ? static_cast<float>(sa) : ft, &xa, &ya);
      cam_grid_.at(transposed_ ? ft : static_cast<float>(sb),
                   transposed_ ? static_cast<float>(sb) : ft, &xb, &yb);
      float row_a = row;
      const float za = depthOnRay(xa, ya, ca, &row_a, row_known ? 1 : 3);
      if (!std::isfinite(za)) continue;
      float row_b = row_a;
      const float zb = depthOnRay(xb, yb, cb, &row_b, 1);
      if (!std::isfinite(zb)) continue;
      row = row_b;
      row_known = true;
      // A span across a surface steeper than max_slope_deg to the line of sight (grazing, or
      // an occlusion edge between the two stripes) gives no reliable depth.
      if (std::abs(za - zb) >
          tan_slope * static_cast<float>(sb - sa + 1) * std::min(za, zb) / f_cam)
        continue;
      proj_grid_.at(ca, row_a, &pa, &unused);
      proj_grid_.at(cb, row_b, &pb, &unused);
      const float bxa = A00 * xa + A01 * ya + A02, bxb = A00 * xb + A01 * yb + A02;
      const float bza = A20 * xa + A21 * ya + A22, bzb = A20 * xb + A21 * yb + A22;
      const float inv = sb > sa ? 1.f / static_cast<float>(sb - sa) : 0.f;
      for (int s_ = s0; s_ < s1; ++s_) {
        const float f = static_cast<float>(s_ - sa) * inv;
        const float bx = bxa + f * (bxb - bxa), bz = bza + f * (bzb - bza),
                    pxn = pa + f * (pb - pa);
        const float z = (pxn * a_.z() - a_.x()) / (bx - pxn * bz);
        if (!(z > 0) || a_.z() + z * bz <= 0) continue;
        const int px = transposed_ ? t : s_, py = transposed_ ? s_ : t;
        out.depth.at<float>(py, px) = z;
        out.confidence.at<uint8_t>(py, px) = conf;
        if (o_.projector_map) out.projector.at<float>(py, px) = column(s_);
        // (Pixels beyond a run's end belong to no curve: the cross-check does not judge a
        // curve by its extrapolated edge.)
        if (o_.curve_map && beyond == 0)
          out.curve.at<uint16_t>(py, px) =
              static_cast<uint16_t>(1 + std::min(65534, 2 * s_ < s0 + s1 ? p.curve : q.curve));
        filled = true;
      }
    }
    return filled;
  };
  // Each labelled centre's depth, computed when a span's turn is checked (negative: not yet).
  const float max_bend = static_cast<float>(o_.max_bend_deg);
  thread_local std::vector<float> centre_z;
  if (max_bend > 0) centre_z.assign(nodes.size(), -1.f);
  float bend_row = NAN;  // the projector row of the line's last centre: a close guess
  auto zOf = [&](int i) {
    float& z = centre_z[static_cast<size_t>(i)];
    if (z < 0) {
      const Node& m = nodes[static_cast<size_t>(i)];
      z = depthAtColumn(transposed_ ? m.t : m.s, transposed_ ? m.s : m.t,
                        static_cast<float>(pattern_.stripeCenter(m.label)), &bend_row, 1);
    }
    return z;
  };
  // The slope of the surface along the line from centre i to centre j: depth change over
  // lateral distance (NaN where a ray misses the light surface).
  auto slopeOf = [&](int i, int j) {
    const float zi = zOf(i), zj = zOf(j);
    const float lateral = (nodes[static_cast<size_t>(j)].s - nodes[static_cast<size_t>(i)].s) *
                          std::min(zi, zj) / f_cam;
    return (zj - zi) / lateral;
  };
  // Whether slopes a and b (lateral distances are positive: angles within ±90°) differ by at
  // most max_bend: cos(α − β) = (1 + ab) / √((1 + a²)(1 + b²)) ≥ cos(max_bend).
  const float cos_bend = static_cast<float>(std::cos(o_.max_bend_deg * M_PI / 180));
  auto within = [&](float a, float b) {
    return 1 + a * b >= cos_bend * std::sqrt((1 + a * a) * (1 + b * b));
  };
  // Per centre: 1 when the span before it on its line was filled, 2 the span after it.
  thread_local std::vector<uint8_t> sides_filled;
  sides_filled.assign(nodes.size(), 0);
  for (int y = 0; y < lines; ++y) {
    const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
    float row = static_cast<float>(projector_.K(1, 2));
    bool row_known = false;  // `row` is a neighbour's, close: one refinement is enough
    bend_row = NAN;
    for (int i = lb; i + 1 < le; ++i) {
      const Node& p = nodes[static_cast<size_t>(i)];
      const Node& q = nodes[static_cast<size_t>(i + 1)];
      if (p.label == kNone || q.label == kNone) continue;
      const int steps = (q.label - p.label) * dir;
      if (steps < 1 || steps > 1 + o_.max_hidden_stripes) continue;
      // Whether the spans on either side run on with consecutive labels.
      const bool left = i > lb && nodes[static_cast<size_t>(i - 1)].label == p.label - dir;
      const bool right = i + 2 < le && nodes[static_cast<size_t>(i + 2)].label == q.label + dir;
      if (steps == 1 && o_.max_span_change > 0) {
        // A span much narrower or wider than the spans on both sides of it (or than the one
        // side there is) runs from one surface onto another: the stripes on either side are
        // right, the surface between them is not the one they bound (a finger's edge in front
        // of another). A surface turning away narrows its spans steadily, not in one dip.
        const float d = q.s - p.s;
        float lo = INFINITY, hi = 0;
        int sides = 0;
        if (left) {
          const float dl = p.s - nodes[static_cast<size_t>(i - 1)].s;
          lo = std::min(lo, dl), hi = std::max(hi, dl), ++sides;
        }
        if (right) {
          const float dr = nodes[static_cast<size_t>(i + 2)].s - q.s;
          lo = std::min(lo, dr), hi = std::max(hi, dr), ++sides;
        }
        const float r = static_cast<float>(sides == 2 ? o_.max_span_change
                                                      : o_.max_span_change * o_.max_span_change);
        if (sides > 0 && (d * r < lo || d > r * hi)) continue;
        if (max_bend > 0 && sides > 0) {
          // A span that turns sharply from the spans on both sides of it (or the one side there
          // is) crosses an occlusion edge whose stripes happen to follow on: its middle lies on
          // neither surface. A surface curving away turns span by span.
          const float here = slopeOf(i, i + 1);
          if (!std::isfinite(here)) continue;
          if (!(left && within(here, slopeOf(i - 1, i))) &&
              !(right && within(here, slopeOf(i + 1, i + 2))))
            continue;
        }
      }
      if (steps > 1) {
        // Spacing per stripe across the gap must match the neighbours' on both sides.
        const float per = (q.s - p.s) / static_cast<float>(steps);
        if (!left || !right) continue;
        const float dl = p.s - nodes[static_cast<size_t>(i - 1)].s,
                    dr = nodes[static_cast<size_t>(i + 2)].s - q.s;
        if (per > 1.25f * std::max(dl, dr) || per < 0.8f * std::min(dl, dr)) continue;
        if (!q.marker) continue;  // a marker hides the stripe between; a gap does not
        // And the stripe between must be there on lines before and after, where this one
        // lost it (under a marker): a stripe hidden all along an occlusion edge (a finger in
        // front of another) is not, and the surface does not run on across the gap.
        auto seen = [&](int missing, int from, int step) {
          for (int k = 1; k <= o_.max_line_gap; ++k) {
            const int l = from + step * k;
            if (l < 0 || l >= lines) return false;
            const float dt = static_cast<float>(rows_per_line * (l - y));
            for (int j = first[static_cast<size_t>(l)]; j < first[static_cast<size_t>(l) + 1];
                 ++j) {
              const Node& m = nodes[static_cast<size_t>(j)];
              if (m.label != missing) continue;
              const float at = m.s - m.slope * dt;  // where it would cross this line
              return at > p.s && at < q.s;
            }
          }
          return false;
        };
        bool all_seen = true;
        for (int k = 1; k < steps && all_seen; ++k)
          all_seen = seen(p.label + k * dir, y, -1) && seen(p.label + k * dir, y, 1);
        if (!all_seen) continue;
      }
      if (fillSpan(p, q, steps, row, row_known, y)) {
        sides_filled[static_cast<size_t>(i)] |= 2;
        sides_filled[static_cast<size_t>(i) + 1] |= 1;
      }
    }
    if (o_.end_reach <= 0) continue;
    // A run's last centre: the pixels towards its stripe's flank on the open side see that
    // stripe's own light, so they lie on the surface the run does. end_reach of the way out,
    // on the column map of the span inside, never past halfway to the next centre on the line.
    for (int i = lb; i < le; ++i) {
      const uint8_t f = sides_filled[static_cast<size_t>(i)];
      if (f != 1 && f != 2) continue;
      const Node& m = nodes[static_cast<size_t>(i)];
      float reach = static_cast<float>(o_.end_reach) * (f == 2 ? m.flank_before : m.flank_after);
      if (f == 2 && i > lb)
        reach = std::min(reach, 0.5f * (m.s - nodes[static_cast<size_t>(i - 1)].s));
      if (f == 1 && i + 1 < le)
        reach = std::min(reach, 0.5f * (nodes[static_cast<size_t>(i + 1)].s - m.s));
      if (!(reach > 0)) continue;
      const Node& p = nodes[static_cast<size_t>(f == 2 ? i : i - 1)];
      const Node& q = nodes[static_cast<size_t>(f == 2 ? i + 1 : i)];
      fillSpan(p, q, (q.label - p.label) * dir, row, row_known, y, f == 2 ? -1 : 1, reach);
    }
  }
}

RangeImage decodeStripes(const uint8_t* data, int width, int height, PixelFormat format,
                         const PinholeModel& camera, const PinholeModel& projector,
                         const StripePattern& pattern, const DecodeOptions& options) {
  return StripeDecoder(camera, projector, pattern, options).decode(data, width, height, format);
}

std::optional<Eigen::Vector3d> intersectColumn(const PinholeModel& camera, double u, double v,
                                               const PinholeModel& projector, double column) {
  const Eigen::Vector3d C = camera.center();
  const Eigen::Vector3d d = camera.pixelRay(u, v);
  const Eigen::Vector3d a = projector.R * C + projector.t, b = projector.R * d;
  double row = projector.K(1, 2);  // the projector row the point lands on, refined below
  std::optional<Eigen::Vector3d> x;
  for (int iter = 0; iter < 6; ++iter) {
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

}  // namespace handscan
