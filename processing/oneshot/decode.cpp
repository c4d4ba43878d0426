#include "processing/oneshot/decode.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>

#include "core/lens.h"
#include "processing/oneshot/decode_steps.h"

namespace handscan {

using decode_steps::kNone;
using decode_steps::Node;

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
  // The steps of decode.h, in order (decode_steps.h), over state kept per thread.
  using namespace decode_steps;
  thread_local DecodeState st;
  cellPlanes(data, width, height, format, transposed_, o_.line_smoothing, st);
  findCentres(o_, st);
  findRuns(o_, st);
  voteLineWindows(pattern_, direction_, st);
  linkCurves(o_, st);
  bridgeGaps(o_, st);
  numberCurves(st);
  voteSequences(o_, pattern_, direction_, st);
  labelCurves(o_, pattern_, st);
  growLabels(o_, pattern_, direction_, st);
  checkLines(pattern_.spec().window, direction_, st);
  smoothCurves(o_, st);
  out.curves = st.curves;
  out.curves_labelled = st.curves_labelled;

  const std::vector<Node>& nodes = st.nodes;
  const std::vector<int>& curve = st.curve;
  const float line_px = st.line_px;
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

// Steps 9 and 10 (decode.h) of one range image: what filling its spans shares.
struct StripeDecoder::Filler {
  Filler(const StripeDecoder& dec, RangeImage& image, const std::vector<Node>& scan_nodes,
         const std::vector<int>& line_first, int line_count, std::vector<float>& z,
         std::vector<uint8_t>& sides)
      : d(dec),
        out(image),
        nodes(scan_nodes),
        first(line_first),
        lines(line_count),
        pattern_(dec.pattern_),
        o_(dec.o_),
        transposed_(dec.transposed_),
        cam_grid_(dec.cam_grid_),
        proj_grid_(dec.proj_grid_),
        a_(dec.a_),
        dir(dec.direction_),
        rows_per_line(image.format == PixelFormat::kBayerRG8 ? 2 : 1),
        along_px(dec.transposed_ ? image.height : image.width),
        across_px(dec.transposed_ ? image.width : image.height),
        tan_slope(static_cast<float>(std::tan(dec.o_.max_slope_deg * M_PI / 180))),
        f_cam(static_cast<float>(dec.camera_.K(0, 0))),
        A00(dec.A_(0, 0)),
        A01(dec.A_(0, 1)),
        A02(dec.A_(0, 2)),
        A20(dec.A_(2, 0)),
        A21(dec.A_(2, 1)),
        A22(dec.A_(2, 2)),
        max_bend(static_cast<float>(dec.o_.max_bend_deg)),
        cos_bend(static_cast<float>(std::cos(dec.o_.max_bend_deg * M_PI / 180))),
        centre_z(z),
        sides_filled(sides) {}

  // 9. The spans of line y (centres [lb, le)): between neighbouring centres with consecutive
  // labels, or across up to two stripes that were not found (under a marker, in noise) when the
  // spacing says so. `row`: the projector row of the last span, a guess for the next.
  void fillSpans(int y, int lb, int le, float& row, bool& row_known);
  // 10. The pixels beyond each run's last centre on line y.
  void fillRunEnds(int y, int lb, int le, float& row, bool& row_known);
  // The pixels of the span from p to q, `steps` stripes apart, on the rows of line y; or, with
  // `beyond` -1 / +1, the `reach` pixels before p / after q, on the same stripe-to-column map.
  // Whether any pixel was filled.
  bool fillSpan(const Node& p, const Node& q, int steps, float& row, bool& row_known, int y,
                int beyond = 0, float reach = 0);
  // Each labelled centre's depth, computed when a span's turn is checked.
  float zOf(int i);
  // The slope of the surface along the line from centre i to centre j: depth change over
  // lateral distance (NaN where a ray misses the light surface).
  float slopeOf(int i, int j);
  // Whether slopes a and b (lateral distances are positive: angles within ±90°) differ by at
  // most max_bend: cos(α − β) = (1 + ab) / √((1 + a²)(1 + b²)) ≥ cos(max_bend).
  bool within(float a, float b) const;

  float depthOnRay(float xn, float yn, float column, float* row, int iterations) const {
    return d.depthOnRay(xn, yn, column, row, iterations);
  }
  float depthAtColumn(float u, float v, float column, float* row, int iterations) const {
    return d.depthAtColumn(u, v, column, row, iterations);
  }

  const StripeDecoder& d;
  RangeImage& out;
  const std::vector<Node>& nodes;  // scan coordinates, line by line
  const std::vector<int>& first;   // line y's centres: [first[y], first[y + 1])
  const int lines;
  const StripePattern& pattern_;
  const DecodeOptions& o_;
  const bool transposed_;
  const UndistortGrid &cam_grid_, &proj_grid_;
  const Eigen::Vector3f& a_;
  const int dir, rows_per_line, along_px, across_px;
  const float tan_slope, f_cam, A00, A01, A02, A20, A21, A22, max_bend, cos_bend;
  std::vector<float>& centre_z;        // negative: not computed yet
  std::vector<uint8_t>& sides_filled;  // 1: the span before the centre was filled, 2: after
  float bend_row = NAN;                // the projector row of the line's last centre: a close guess
};

bool StripeDecoder::Filler::fillSpan(const Node& p, const Node& q, int steps, float& row,
                                     bool& row_known, int y, int beyond, float reach) {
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
    if (std::abs(za - zb) > tan_slope * static_cast<float>(sb - sa + 1) * std::min(za, zb) / f_cam)
      continue;
    proj_grid_.at(ca, row_a, &pa, &unused);
    proj_grid_.at(cb, row_b, &pb, &unused);
    const float bxa = A00 * xa + A01 * ya + A02, bxb = A00 * xb + A01 * yb + A02;
    const float bza = A20 * xa + A21 * ya + A22, bzb = A20 * xb + A21 * yb + A22;
    const float inv = sb > sa ? 1.f / static_cast<float>(sb - sa) : 0.f;
    for (int s_ = s0; s_ < s1; ++s_) {
      const float f = static_cast<float>(s_ - sa) * inv;
      const float bx = bxa + f * (bxb - bxa), bz = bza + f * (bzb - bza), pxn = pa + f * (pb - pa);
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
}

float StripeDecoder::Filler::zOf(int i) {
  float& z = centre_z[static_cast<size_t>(i)];
  if (z < 0) {
    const Node& m = nodes[static_cast<size_t>(i)];
    z = depthAtColumn(transposed_ ? m.t : m.s, transposed_ ? m.s : m.t,
                      static_cast<float>(pattern_.stripeCenter(m.label)), &bend_row, 1);
  }
  return z;
}

float StripeDecoder::Filler::slopeOf(int i, int j) {
  const float zi = zOf(i), zj = zOf(j);
  const float lateral = (nodes[static_cast<size_t>(j)].s - nodes[static_cast<size_t>(i)].s) *
                        std::min(zi, zj) / f_cam;
  return (zj - zi) / lateral;
}

bool StripeDecoder::Filler::within(float a, float b) const {
  return 1 + a * b >= cos_bend * std::sqrt((1 + a * a) * (1 + b * b));
}

void StripeDecoder::Filler::fillSpans(int y, int lb, int le, float& row, bool& row_known) {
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
          for (int j = first[static_cast<size_t>(l)]; j < first[static_cast<size_t>(l) + 1]; ++j) {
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
}

void StripeDecoder::Filler::fillRunEnds(int y, int lb, int le, float& row, bool& row_known) {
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

  // 9–10, line by line.
  thread_local std::vector<float> centre_z;
  if (static_cast<float>(o_.max_bend_deg) > 0) centre_z.assign(nodes.size(), -1.f);
  thread_local std::vector<uint8_t> sides_filled;
  sides_filled.assign(nodes.size(), 0);
  Filler f(*this, out, nodes, first, lines, centre_z, sides_filled);
  for (int y = 0; y < lines; ++y) {
    const int lb = first[static_cast<size_t>(y)], le = first[static_cast<size_t>(y) + 1];
    float row = static_cast<float>(projector_.K(1, 2));
    bool row_known = false;  // `row` is a neighbour's, close: one refinement is enough
    f.bend_row = NAN;
    f.fillSpans(y, lb, le, row, row_known);
    if (o_.end_reach <= 0) continue;
    f.fillRunEnds(y, lb, le, row, row_known);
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
