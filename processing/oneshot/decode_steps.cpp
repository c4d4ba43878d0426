#include "processing/oneshot/decode_steps.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace handscan::decode_steps {
namespace {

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

void cellPlanes(const uint8_t* data, int width, int height, PixelFormat format, bool transposed,
                bool line_smoothing, DecodeState& st) {
  st.bayer = format == PixelFormat::kBayerRG8;
  const bool bayer = st.bayer;
  const int stride = width * bytesPerPixel(format);
  // 1. Cell planes, then transposed so that a scan line is a row.
  const int cw = bayer ? width / 2 : width, ch = bayer ? height / 2 : height;
  cv::Mat& R = st.r;
  cv::Mat& G = st.g;
  cv::Mat& B = st.b;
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
  if (transposed) {
    cv::transpose(R, st.rt);
    cv::transpose(G, st.gt);
    cv::transpose(B, st.bt);
    cv::swap(R, st.rt);
    cv::swap(G, st.gt);
    cv::swap(B, st.bt);
  }
  // Stripes run across the lines: averaging three neighbouring lines cuts the sensor noise
  // that would otherwise make spurious maxima on the stripes' flanks, without moving them.
  if (line_smoothing) {
    cv::Mat& rs = st.rt;
    cv::Mat& bs = st.bt;
    cv::blur(R, rs, cv::Size(1, 3));
    cv::blur(B, bs, cv::Size(1, 3));
    cv::swap(R, rs);
    cv::swap(B, bs);
  }
  st.beta = static_cast<float>(blueBalance(R, B));
  st.lines = R.rows;
  st.along = R.cols;
  st.line_px = bayer ? 2.f : 1.f;
}

void findCentres(const DecodeOptions& o, DecodeState& st) {
  const cv::Mat &R = st.r, &G = st.g, &B = st.b;
  const float beta = st.beta;
  const int lines = st.lines, along = st.along;
  const bool bayer = st.bayer;
  const float edge_level = static_cast<float>(o.centre_edge_level);
  std::vector<Node>& nodes = st.nodes;
  nodes.clear();
  std::vector<int>& first = st.first;
  first.assign(static_cast<size_t>(lines) + 1, 0);
  std::vector<float>& level = st.level;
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
      marker |= g[x] > o.min_level && g[x] > l1;
      if (l1 < o.min_level || l1 < level[static_cast<size_t>(x - 1)] ||
          l1 <= level[static_cast<size_t>(x + 1)])
        continue;
      if (g[x] > 0.6f * l1) continue;
      // A stripe stands out from the dark on both sides; a bump on a flank does not.
      float min_l = l1, min_r = l1;
      for (int k = 1; k <= 3; ++k) {
        if (x - k >= 0) min_l = std::min(min_l, level[static_cast<size_t>(x - k)]);
        if (x + k < along) min_r = std::min(min_r, level[static_cast<size_t>(x + k)]);
      }
      if (l1 - std::max(min_l, min_r) < o.min_prominence) continue;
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
}

void findRuns(const DecodeOptions& o, DecodeState& st) {
  const std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const int lines = st.lines;
  // starts[i] when node i starts a new run on its line.
  std::vector<uint8_t>& starts = st.starts;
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
          d > o.max_gap * std::min(dp, dn) || d * o.max_gap < std::max(dp, dn);
    }
  }
}

void voteLineWindows(const StripePattern& pattern, int dir, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const std::vector<uint8_t>& starts = st.starts;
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
  for (int y = 0; y < st.lines; ++y) {
    const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
    for (int b = lb; b < le;) {
      int e = b + 1;
      while (e < le && !starts[static_cast<size_t>(e)])
        ++e;
      // Each stripe counts the segment's windows that contain it: the stripes at a segment's
      // ends, which a chance match beyond an occlusion edge may have added, weigh least.
      voteWindows(
          pattern, dir, e - b, [&](int j) { return nodes[static_cast<size_t>(b + j)].colour; },
          [&](int q, int label, int c, int m) {
            vote(nodes[static_cast<size_t>(b + q)], label, m >= 2 ? static_cast<float>(c) : 0.25f);
          },
          st.window_offset, st.window_code);
      b = e;
    }
  }
}

void linkCurves(const DecodeOptions& o, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const std::vector<uint8_t>& starts = st.starts;
  const int lines = st.lines;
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
  const float kink = static_cast<float>(o.max_kink_px);
  for (int y = 0; y + 1 < lines; ++y) {
    const int ab = first[static_cast<size_t>(y)], ae = first[static_cast<size_t>(y) + 1];
    const int bb = ae, be = first[static_cast<size_t>(y) + 2];
    for (int i = ab; i < ae; ++i) {
      Node& a = nodes[static_cast<size_t>(i)];
      const float tol =
          0.4f * std::min(spacing(i, ab, ae), 3.f * static_cast<float>(o.min_spacing_px));
      const int j = nearest(a, bb, be, tol);
      if (j == kNone) continue;
      Node& c = nodes[static_cast<size_t>(j)];
      const float tol_c =
          0.4f * std::min(spacing(j, bb, be), 3.f * static_cast<float>(o.min_spacing_px));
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
        if (std::abs(ga - gc) > o.max_gap_change * std::min(ga, gc)) jump = true;
      }
      if (jump) continue;
      a.next = j;
      c.prev = i;
    }
  }
}

void bridgeGaps(const DecodeOptions& o, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const int lines = st.lines;
  const float line_px = st.line_px;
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
          for (int d = 1; d <= o.max_line_gap + 1; ++d) {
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
            for (int d = 1; d <= o.max_line_gap + 1 && y + d < lines; ++d) {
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
}

void numberCurves(DecodeState& st) {
  const std::vector<Node>& nodes = st.nodes;
  // Curves, numbered; and the curves side by side: the curve after each one along the scan,
  // where the lines crossing both agree (at least 3 of them, 4 in 5 of those leaving it), and it
  // is the one before in return. Chained, these are sequences of stripes across the surface
  // that no single line need cross in full (along a finger that lies oblique to the lines).
  std::vector<int>& curve = st.curve;
  curve.assign(nodes.size(), kNone);
  int curves = 0;
  for (size_t h = 0; h < nodes.size(); ++h) {
    if (nodes[h].prev != kNone) continue;
    for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next)
      curve[static_cast<size_t>(i)] = curves;
    ++curves;
  }
  st.curves = curves;
  st.curves_labelled = 0;
}

void voteSequences(const DecodeOptions& o, const StripePattern& pattern, int dir, DecodeState& st) {
  const std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const std::vector<int>& curve = st.curve;
  const int lines = st.lines, curves = st.curves;
  // Fragments (curves of a few centres: noise, a stripe's broken end) are stepped over when
  // the curves on either side are one stripe apart, so that they do not break the sequence.
  std::vector<int>& curve_len = st.curve_len;
  curve_len.assign(static_cast<size_t>(curves), 0);
  for (size_t i = 0; i < nodes.size(); ++i)
    ++curve_len[static_cast<size_t>(curve[i])];
  std::vector<uint64_t>& edges = st.edges;
  edges.clear();
  std::vector<int> longs;
  std::vector<float> gaps;
  for (int y = 0; y < lines; ++y) {
    longs.clear();
    for (int i = first[static_cast<size_t>(y)]; i < first[static_cast<size_t>(y) + 1]; ++i)
      if (curve_len[static_cast<size_t>(curve[static_cast<size_t>(i)])] >= o.min_curve_length)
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
      const float seq_gap = static_cast<float>(o.max_sequence_gap);
      if (!(g < seq_gap * std::min(gp, gn) && g * seq_gap > std::max(gp, gn))) continue;
      edges.push_back(static_cast<uint64_t>(curve[static_cast<size_t>(a)]) << 32 |
                      static_cast<uint32_t>(curve[static_cast<size_t>(c)]));
    }
  }
  std::sort(edges.begin(), edges.end());
  // The pairs seen on at least two lines, per curve (edges are sorted by the first curve).
  std::vector<int>& succ = st.succ;
  std::vector<int>& pred = st.pred;
  std::vector<int>& begin = st.pairs_begin;  // CSR: pairs of curve a at [begin[a], begin[a+1])
  std::vector<int>& to = st.pairs_to;
  std::vector<int>& count = st.pairs_count;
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
  std::vector<int>& preds = st.preds;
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
  std::vector<int>& curve_colour = st.curve_colour;
  curve_colour.assign(static_cast<size_t>(curves), 0);
  for (size_t i = 0; i < nodes.size(); ++i)
    curve_colour[static_cast<size_t>(curve[i])] = nodes[i].colour;
  // Windows along each sequence vote like windows along a line, once per curve (each weighs as
  // much as the lines that saw the pair on average: the curve's share of them).
  std::vector<std::pair<int, float>>& seq_votes = st.sequence_votes;  // per curve
  seq_votes.assign(static_cast<size_t>(curves), {kNone, 0.f});
  std::vector<int> seq;
  for (int h = 0; h < curves; ++h) {
    if (pred[static_cast<size_t>(h)] != kNone) continue;
    seq.clear();
    for (int c = h; c != kNone && seq.size() < 100000; c = succ[static_cast<size_t>(c)])
      seq.push_back(c);
    voteWindows(
        pattern, dir, static_cast<int>(seq.size()),
        [&](int j) { return curve_colour[static_cast<size_t>(seq[static_cast<size_t>(j)])]; },
        [&](int q, int label, int c, int m) {
          auto& v = seq_votes[static_cast<size_t>(seq[static_cast<size_t>(q)])];
          if (m >= 2 && c > v.second) v = {label, static_cast<float>(c)};
        },
        st.window_offset, st.window_code);
  }
}

void labelCurves(const DecodeOptions& o, const StripePattern& pattern, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& curve = st.curve;
  const std::vector<std::pair<int, float>>& seq_votes = st.sequence_votes;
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
    const bool accepted = label != kNone && best >= o.min_curve_votes &&
                          best >= o.min_agreement * total &&
                          pattern.symbol(label) == nodes[h].colour;
    st.curves_labelled += accepted;
    for (int i = static_cast<int>(h); i != kNone; i = nodes[static_cast<size_t>(i)].next) {
      Node& s = nodes[static_cast<size_t>(i)];
      if (accepted) {
        const bool contradicted = s.own_label != kNone && s.own_label != label && s.own_w >= 1;
        s.label = contradicted ? kNone : label;
        s.agreement = best / total;
      } else if (s.own_w >= 4 && pattern.symbol(s.own_label) == s.colour) {
        s.label = s.own_label;  // a long segment of its own line
      }
    }
  }
}

void growLabels(const DecodeOptions& o, const StripePattern& pattern, int dir, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const std::vector<uint8_t>& starts = st.starts;
  const std::vector<int>& curve = st.curve;
  const int lines = st.lines, curves = st.curves;
  // Growth: an unlabelled curve beside labelled ones takes the label that its neighbours on
  // the lines crossing both imply, when its colour is that label's and the lines agree (at least
  // min_curve_votes of them, min_agreement of its votes). A few rounds reach across a surface
  // whose own windows were too short or broken (a finger's sides, around a marker).
  std::vector<std::pair<int, float>>& grow = st.grow;  // per curve: (label, weight)
  std::vector<float>& grow_total = st.grow_total;
  for (int round = 0; round < o.growth_rounds; ++round) {
    grow.assign(static_cast<size_t>(curves), {kNone, 0.f});
    grow_total.assign(static_cast<size_t>(curves), 0.f);
    auto offer = [&](const Node& from, int to_index, int label) {
      const Node& to = nodes[static_cast<size_t>(to_index)];
      if (to.label != kNone || label < 0 || label >= pattern.stripeCount()) return;
      const size_t c = static_cast<size_t>(curve[static_cast<size_t>(to_index)]);
      grow_total[c] += 1;
      if (pattern.symbol(label) != to.colour) return;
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
      if (g.first == kNone || g.second < o.growth_votes ||
          g.second < o.growth_agreement * grow_total[c])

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
      ++st.curves_labelled;
    }
    if (!grew) break;
  }
}

void checkLines(int window, int dir, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& first = st.first;
  const std::vector<uint8_t>& starts = st.starts;
  const int lines = st.lines, n = window;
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
}

void smoothCurves(const DecodeOptions& o, DecodeState& st) {
  std::vector<Node>& nodes = st.nodes;
  const float line_px = st.line_px;
  std::vector<float>& smooth_s = st.smooth_s;
  std::vector<float>& slope = st.slope;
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
    const int hmax = std::clamp(o.smooth_lines, 0, 4);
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
}

}  // namespace handscan::decode_steps
