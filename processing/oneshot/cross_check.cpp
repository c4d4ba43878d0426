#include "processing/oneshot/cross_check.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "core/lens.h"

namespace handscan {
namespace {

struct CurveTally {
  int samples = 0, confirmed = 0, conflicts = 0;
};

// A decoded pixel of view a: the point in a's camera frame.
Eigen::Vector3f cameraPoint(const StripeDecoder& dec, int x, int y, float z) {
  const Eigen::Vector2f n = dec.normalised(static_cast<float>(x), static_cast<float>(y));
  return {n.x() * z, n.y() * z, z};
}

// Where the set's surface is: the box holding all but the outermost share of its points on
// each axis, widened by a margin. A curve decoded far off (a label dozens of stripes out lands
// its points hundreds of millimetres along the ray) falls outside it, where no other view's
// surface need be to contradict it. Unbounded when there are too few points to tell.
struct SurfaceBox {
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(-INFINITY),
                  hi = Eigen::Vector3f::Constant(INFINITY);
  bool outside(const Eigen::Vector3f& world) const {
    return (world.array() < lo.array()).any() || (world.array() > hi.array()).any();
  }
};

// Camera frame → world, x_w = R^T (x_c - t), in float.
struct ToWorld {
  Eigen::Matrix3f Rt;
  Eigen::Vector3f t;
  explicit ToWorld(const PinholeModel& cam)
      : Rt(cam.R.transpose().cast<float>()), t(cam.t.cast<float>()) {}
  Eigen::Vector3f operator()(const Eigen::Vector3f& xc) const { return Rt * (xc - t); }
};

SurfaceBox surfaceBox(const std::vector<const StripeDecoder*>& decoders,
                      const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o) {
  SurfaceBox box;
  if (o.outlier_share <= 0) return box;
  const int step = 2 * std::max(1, o.step);
  std::array<std::vector<float>, 3> axis;
  for (size_t a = 0; a < ranges.size(); ++a) {
    const RangeImage& ra = *ranges[a];
    const ToWorld world(decoders[a]->camera());
    for (int y = step / 2; y < ra.height; y += step)
      for (int x = step / 2; x < ra.width; x += step) {
        const float z = ra.depth.at<float>(y, x);
        if (!std::isfinite(z)) continue;
        const Eigen::Vector3f X = world(cameraPoint(*decoders[a], x, y, z));
        for (size_t k = 0; k < 3; ++k)
          axis[k].push_back(X[static_cast<int>(k)]);
      }
  }
  if (axis[0].size() < 1000) return box;
  for (size_t k = 0; k < 3; ++k) {
    auto& v = axis[k];
    const auto n = static_cast<std::ptrdiff_t>(v.size());
    const auto i0 = static_cast<std::ptrdiff_t>(o.outlier_share * static_cast<double>(n));
    std::nth_element(v.begin(), v.begin() + i0, v.end());
    box.lo[static_cast<int>(k)] =
        v[static_cast<size_t>(i0)] - static_cast<float>(o.volume_margin_mm);
    std::nth_element(v.begin(), v.begin() + (n - 1 - i0), v.end());
    box.hi[static_cast<int>(k)] =
        v[static_cast<size_t>(n - 1 - i0)] + static_cast<float>(o.volume_margin_mm);
  }
  return box;
}

// Where each view sees one smooth surface all around a pixel (its 3×3 decoded, within
// agree_mm): the nearest depth there; NaN at its edges, where a rounded projection could land
// on the surface behind. Into `surface`, reused from call to call (fresh images of this size
// cost page faults more than the work).
void smoothSurfaces(const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o,
                    std::vector<cv::Mat>& surface) {
  surface.resize(ranges.size());
  tbb::parallel_for(size_t{0}, ranges.size(), [&](size_t b) {
    thread_local cv::Mat d, lo, hi;
    const RangeImage& rb = *ranges[b];
    rb.depth.copyTo(d);
    cv::patchNaNs(d, 1e9);
    cv::erode(d, lo, cv::Mat());
    cv::dilate(d, hi, cv::Mat());
    surface[b].create(d.size(), CV_32F);
    for (int y = 0; y < d.rows; ++y) {
      const float *l = lo.ptr<float>(y), *h = hi.ptr<float>(y);
      float* out = surface[b].ptr<float>(y);
      for (int x = 0; x < d.cols; ++x)
        out[x] = l[x] < 1e8f && h[x] - l[x] <= static_cast<float>(o.agree_mm) ? l[x] : NAN;
    }
  });
}

// Another view as seen from view a: x_b = M x_a + m (camera frames), its intrinsics, and its
// smooth surface.
struct OtherView {
  Eigen::Matrix3f M;
  Eigen::Vector3f m;
  float fx, fy, skew, cx, cy;
  LensDistortion<float> lens;
  const cv::Mat* surface;

  // The depth of point xa (a's frame) in this view, and this view's surface there (NaN where
  // it has none); false when the point is behind it or off its image. `at`: where it lands,
  // pixel (i, j) covering [i, i + 1) × [j, j + 1) (its centre at i + 0.5).
  bool look(const Eigen::Vector3f& xa, float* z, float* surface_z,
            Eigen::Vector2f* at = nullptr) const {
    const Eigen::Vector3f xb = M * xa + m;
    if (xb.z() <= 0) return false;
    const float px = xb.x() / xb.z(), py = xb.y() / xb.z();
    float dx, dy;
    lens.apply(px, py, &dx, &dy);
    const float fu = fx * dx + skew * dy + cx + 0.5f, fv = fy * dy + cy + 0.5f;
    if (!(fu >= 0 && fv >= 0 && fu < static_cast<float>(surface->cols) &&
          fv < static_cast<float>(surface->rows)))
      return false;
    *z = xb.z();
    *surface_z = surface->at<float>(static_cast<int>(fv), static_cast<int>(fu));
    if (at) *at = {fu, fv};
    return true;
  }
};

std::vector<OtherView> othersOf(size_t a, const std::vector<const StripeDecoder*>& decoders,
                                const std::vector<cv::Mat>& surface) {
  const PinholeModel& ca = decoders[a]->camera();
  std::vector<OtherView> others;
  for (size_t b = 0; b < decoders.size(); ++b) {
    if (b == a) continue;
    const PinholeModel& cb = decoders[b]->camera();
    const Eigen::Matrix3d M = cb.R * ca.R.transpose();
    others.push_back({M.cast<float>(), (cb.t - M * ca.t).cast<float>(),
                      static_cast<float>(cb.K(0, 0)), static_cast<float>(cb.K(1, 1)),
                      static_cast<float>(cb.K(0, 1)), static_cast<float>(cb.K(0, 2)),
                      static_cast<float>(cb.K(1, 2)), LensDistortion<float>::from(cb.dist),
                      &surface[b]});
  }
  return others;
}

// A view's stripe centres by scan line, to ask whether it sees a stripe of some colour at a
// pixel (labelled or not). A copy: the views' labels change while others look.
struct CentreIndex {
  struct Centre {
    float s, t, slope;  // across and along the scan lines (px); ds/dt
    int colour, label;
  };
  std::vector<Centre> centres;
  std::vector<int> first;  // centres of line l at [first[l], first[l + 1])
  float line_px = 2;
  bool transposed = false;
  CentreIndex(const RangeImage& r, bool transposed_scan)
      : line_px(r.format == PixelFormat::kBayerRG8 ? 2.f : 1.f), transposed(transposed_scan) {
    const int lines = r.centres.empty() ? 0 : r.centres.back().line + 1;
    first.assign(static_cast<size_t>(lines) + 1, 0);
    centres.reserve(r.centres.size());
    for (const StripeCentre& c : r.centres) {
      ++first[static_cast<size_t>(c.line) + 1];
      centres.push_back(
          {transposed ? c.v : c.u, transposed ? c.u : c.v, c.slope, c.colour, c.label});
    }
    for (int l = 0; l < lines; ++l)
      first[static_cast<size_t>(l) + 1] += first[static_cast<size_t>(l)];
    for (int l = 0; l < lines; ++l)  // in order across the line (smoothing may swap a pair)
      std::sort(centres.begin() + first[static_cast<size_t>(l)],
                centres.begin() + first[static_cast<size_t>(l) + 1],
                [](const Centre& x, const Centre& y) { return x.s < y.s; });
  }
  // At pixel (u, v): whether the nearest centre of `colour` within tol_px across its stripe
  // is unlabelled or labelled `label` (false when there is none, or it has another label).
  bool sees(float u, float v, int colour, int label, float tol_px) const {
    const float s = transposed ? v : u, t = transposed ? u : v;
    const int l0 = static_cast<int>(t / line_px);
    bool found = false;
    float best = tol_px;
    // Centres a line or less away shift by slope × line_px across it: slopes stay below 2.
    const float reach = tol_px + 2 * line_px;
    for (int l = std::max(0, l0 - 1); l <= l0 + 1 && l + 1 < static_cast<int>(first.size()); ++l) {
      const auto b = centres.begin() + first[static_cast<size_t>(l)],
                 e = centres.begin() + first[static_cast<size_t>(l) + 1];
      for (auto it =
               std::lower_bound(b, e, s - reach, [](const Centre&x, float v) { return x.s < v; });
           it != e && it->s <= s + reach; ++it) {
        const Centre& c = *it;
        if (c.colour != colour || std::abs(c.t - t) > line_px) continue;
        const float d = std::abs(c.s + c.slope * (t - c.t) - s);
        if (d >= best) continue;
        best = d;
        found = c.label < 0 || c.label == label;
      }
    }
    return found;
  }
};

// Curves no label was decided for take the label under which the other views confirm their
// points: every candidate of the curve's colour puts the sampled centres somewhere along their
// rays, and only the true one lands them on the surface other cameras decoded (Kawasaki,
// Furukawa et al. use the same multi-view consistency to disambiguate grid patterns). The
// winner must be confirmed on most samples and stand clear of the runner-up. Returns how many
// curves were labelled; their views are filled again.
int labelFromOtherViews(const std::vector<const StripeDecoder*>& decoders,
                        const std::vector<RangeImage*>& ranges, const StripePattern& pattern,
                        const CrossCheckOptions& o, const std::vector<cv::Mat>& surface,
                        const SurfaceBox& box) {
  std::vector<int> labelled(ranges.size(), 0);
  std::vector<CentreIndex> stripes;
  for (size_t b = 0; b < ranges.size(); ++b)
    stripes.emplace_back(*ranges[b], decoders[b]->transposed());
  tbb::parallel_for(size_t{0}, ranges.size(), [&](size_t a) {
    RangeImage& ra = *ranges[a];
    const StripeDecoder& dec = *decoders[a];
    const std::vector<OtherView> others = othersOf(a, decoders, surface);
    std::vector<const CentreIndex*> other_stripes;
    for (size_t b = 0; b < ranges.size(); ++b)
      if (b != a) other_stripes.push_back(&stripes[b]);
    // Each curve's centres (in line order), and whether it has a label.
    std::vector<std::vector<int>> curves(static_cast<size_t>(std::max(0, ra.curves)));
    std::vector<uint8_t> labelled_curve(curves.size(), 0);
    for (size_t i = 0; i < ra.centres.size(); ++i) {
      const StripeCentre& c = ra.centres[i];
      if (c.curve < 0 || static_cast<size_t>(c.curve) >= curves.size()) continue;
      curves[static_cast<size_t>(c.curve)].push_back(static_cast<int>(i));
      labelled_curve[static_cast<size_t>(c.curve)] |= c.label >= 0;
    }
    const float agree = static_cast<float>(o.agree_mm);
    const float stripe_tol = static_cast<float>(o.transfer_stripe_px);
    const ToWorld world(dec.camera());
    std::vector<int> score(static_cast<size_t>(pattern.stripeCount())), candidates;
    // Whether centre c under `label` lands on another view's surface (`row`: the projector
    // row, carried from label to label along the centre's ray).
    auto confirmed = [&](const StripeCentre& c, const Eigen::Vector2f& n, int label, float* row) {
      const float z =
          dec.depthAtColumn(c.u, c.v, static_cast<float>(pattern.stripeCenter(label)), row, 2);
      if (!std::isfinite(z)) return false;
      const Eigen::Vector3f xa(n.x() * z, n.y() * z, z);
      if (box.outside(world(xa))) return false;
      // Or, where the others decoded no surface, two of them see a stripe of its colour at the
      // point, unlabelled or with this label (a wrong label puts it off the surface, where a
      // camera sees a stripe centre only by chance).
      int seen = 0;
      for (size_t k = 0; k < others.size(); ++k) {
        float zb, sb;
        Eigen::Vector2f at;
        if (!others[k].look(xa, &zb, &sb, &at)) continue;
        if (std::isfinite(sb)) {
          if (std::abs(zb - sb) <= agree) return true;
          continue;
        }
        if (o.transfer_stripe_views > 0 &&
            other_stripes[k]->sees(at.x() - 0.5f, at.y() - 0.5f, c.colour, label, stripe_tol))
          ++seen;
      }
      return o.transfer_stripe_views > 0 && seen >= o.transfer_stripe_views;
    };
    for (size_t curve = 0; curve < curves.size(); ++curve) {
      const std::vector<int>& members = curves[curve];
      if (labelled_curve[curve] || static_cast<int>(members.size()) < o.transfer_min_centres)
        continue;
      const int colour = ra.centres[static_cast<size_t>(members[0])].colour;
      auto centre = [&](int k, int of) -> const StripeCentre& {
        return ra.centres[static_cast<size_t>(members[static_cast<size_t>(
            (2 * k + 1) * members.size() / (2 * static_cast<size_t>(of)))])];
      };
      // Candidates: the labels of its colour under which any of four spread centres is
      // confirmed; then all the samples for those.
      candidates.clear();
      std::fill(score.begin(), score.end(), 0);
      for (int k = 0; k < 4; ++k) {
        const StripeCentre& c = centre(k, 4);
        const Eigen::Vector2f n = dec.normalised(c.u, c.v);
        float row = NAN;
        for (int label = 0; label < pattern.stripeCount(); ++label)
          if (pattern.symbol(label) == colour && confirmed(c, n, label, &row) &&
              score[static_cast<size_t>(label)]++ == 0)
            candidates.push_back(label);
      }
      if (candidates.empty()) continue;
      const int samples = std::min<int>(o.transfer_samples, static_cast<int>(members.size()));
      std::fill(score.begin(), score.end(), 0);
      for (int k = 0; k < samples; ++k) {
        const StripeCentre& c = centre(k, samples);
        const Eigen::Vector2f n = dec.normalised(c.u, c.v);
        float row = NAN;
        for (int label : candidates)
          score[static_cast<size_t>(label)] += confirmed(c, n, label, &row);
      }
      int best = -1, first = 0, second = 0;
      for (int label = 0; label < pattern.stripeCount(); ++label) {
        const int v = score[static_cast<size_t>(label)];
        if (v > first)
          second = first, first = v, best = label;
        else if (v > second)
          second = v;
      }
      if (best < 0 || first < 3 || first < o.transfer_share * samples ||
          second > o.transfer_rival * first)
        continue;
      for (int i : members) {
        ra.centres[static_cast<size_t>(i)].label = best;
        ra.centres[static_cast<size_t>(i)].agreement = static_cast<float>(first) / samples;
      }
      ++labelled[a];
    }
    if (labelled[a] > 0) dec.fill(&ra);
  });
  int total = 0;
  for (int n : labelled)
    total += n;
  return total;
}

// carveFreeSpace (cross_check.h) against the set's box.
size_t carve(const std::vector<const StripeDecoder*>& decoders,
             const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o,
             const SurfaceBox& box) {
  const size_t views = ranges.size();
  // (A thread_local is not captured: the workers are handed references to the caller's.)
  thread_local std::vector<cv::Mat> surface_kept, remove_kept;
  std::vector<cv::Mat>& surface = surface_kept;
  std::vector<cv::Mat>& remove = remove_kept;
  smoothSurfaces(ranges, o, surface);
  remove.resize(views);
  tbb::parallel_for(size_t{0}, views, [&](size_t a) {
    const RangeImage& ra = *ranges[a];
    remove[a].create(ra.height, ra.width, CV_8U);
    remove[a].setTo(0);
    const std::vector<OtherView> others = othersOf(a, decoders, surface);
    const ToWorld world(decoders[a]->camera());
    const float conflict = static_cast<float>(o.conflict_mm),
                agree = static_cast<float>(o.agree_mm);
    auto carved = [&](int x, int y) {
      const float z = ra.depth.at<float>(y, x);
      if (!std::isfinite(z)) return false;
      const Eigen::Vector3f xa = cameraPoint(*decoders[a], x, y, z);
      if (box.outside(world(xa))) return true;
      bool in_front = false;
      for (const OtherView& b : others) {
        float zxb, zb;
        if (!b.look(xa, &zxb, &zb)) continue;
        if (!std::isfinite(zb)) continue;
        if (std::abs(zxb - zb) <= agree) return false;  // another view confirms it
        in_front |= zxb < zb - conflict;
      }
      return in_front;
    };
    // Every other pixel of every other row; around each one carved, all of them (what is in
    // front comes in patches and strips, wider than the sampling).
    cv::Mat& out = remove[a];
    for (int y = 0; y < ra.height; y += 2)
      for (int x = 0; x < ra.width; x += 2) {
        if (!carved(x, y)) continue;
        out.at<uint8_t>(y, x) = 1;
        for (int j = std::max(0, y - 2); j <= std::min(ra.height - 1, y + 2); ++j)
          for (int i = std::max(0, x - 2); i <= std::min(ra.width - 1, x + 2); ++i)
            if (!out.at<uint8_t>(j, i) && ((i | j) & 1) && carved(i, j)) out.at<uint8_t>(j, i) = 1;
      }
  });
  size_t removed = 0;
  for (size_t a = 0; a < views; ++a) {
    RangeImage& ra = *ranges[a];
    removed += static_cast<size_t>(cv::countNonZero(remove[a]));
    ra.depth.setTo(NAN, remove[a]);
    ra.confidence.setTo(0, remove[a]);
    if (!ra.projector.empty()) ra.projector.setTo(NAN, remove[a]);
    if (!ra.curve.empty()) ra.curve.setTo(0, remove[a]);
  }
  return removed;
}

}  // namespace

CrossCheckStats crossCheck(const std::vector<const StripeDecoder*>& decoders,
                           const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o) {
  CrossCheckStats stats;
  const size_t views = ranges.size();
  std::vector<std::unordered_map<int, CurveTally>> tally(views);
  const int step = std::max(1, o.step);
  const auto box = surfaceBox(decoders, ranges, o);
  std::vector<cv::Mat> depth(views);  // headers: the views' depth as the "surface" they see
  for (size_t b = 0; b < views; ++b)
    depth[b] = ranges[b]->depth;
  std::vector<std::pair<size_t, int>> contradicted;  // (view, curve) a point lies in front of
  for (size_t a = 0; a < views; ++a) {
    const RangeImage& ra = *ranges[a];
    if (ra.curve.empty()) continue;
    const ToWorld world(decoders[a]->camera());
    std::vector<OtherView> others = othersOf(a, decoders, depth);
    std::vector<size_t> other_index;
    for (size_t b = 0; b < views; ++b)
      if (b != a) other_index.push_back(b);
    for (int y = step / 2; y < ra.height; y += step)
      for (int x = step / 2; x < ra.width; x += step) {
        const float z = ra.depth.at<float>(y, x);
        if (!std::isfinite(z)) continue;
        const int curve = ra.curve.at<uint16_t>(y, x) - 1;
        if (curve < 0) continue;
        const Eigen::Vector3f xa = cameraPoint(*decoders[a], x, y, z);
        if (box.outside(world(xa))) {
          CurveTally& t = tally[a][curve];
          ++t.samples;
          t.conflicts += 2;  // off the set's surface: a conflict that needs no other view
          continue;
        }
        bool confirmed = false;
        contradicted.clear();
        for (size_t k = 0; k < others.size(); ++k) {
          const RangeImage& rb = *ranges[other_index[k]];
          if (rb.curve.empty()) continue;
          float zx, zb;
          Eigen::Vector2f at;
          if (!others[k].look(xa, &zx, &zb, &at) || !std::isfinite(zb)) continue;
          const int u = static_cast<int>(at.x()), v = static_cast<int>(at.y());
          if (std::abs(zx - zb) <= o.agree_mm) {
            confirmed = true;
          } else if (zx < zb - o.conflict_mm) {
            // The point floats in front of what b sees along that ray: one of them is wrong.
            contradicted.emplace_back(other_index[k], rb.curve.at<uint16_t>(v, u) - 1);
          }
        }
        CurveTally& t = tally[a][curve];
        ++t.samples;
        t.confirmed += confirmed;
        if (!contradicted.empty()) {
          if (!confirmed) ++t.conflicts;
          // A confirmed point in front of b's surface: b decoded that surface too far.
          // Unconfirmed, it is its word against b's: both count a conflict.
          for (const auto& [b, cb] : contradicted)
            if (cb >= 0) ++tally[b][cb].conflicts;
        }
      }
  }
  std::vector<uint8_t> rejected, changed_view(views, 0);
  for (size_t a = 0; a < views; ++a) {
    RangeImage& ra = *ranges[a];
    rejected.assign(static_cast<size_t>(ra.curves) + 1, 0);
    bool changed = false;
    for (const auto& [curve, t] : tally[a]) {
      ++stats.curves;
      if (t.conflicts < 2 || t.conflicts < o.min_share * std::max(1, t.samples)) continue;
      ++stats.rejected;
      if (curve >= 0 && static_cast<size_t>(curve) < rejected.size())
        rejected[static_cast<size_t>(curve)] = 1;
    }
    for (auto& c : ra.centres)
      if (c.curve >= 0 && static_cast<size_t>(c.curve) < rejected.size() &&
          rejected[static_cast<size_t>(c.curve)] && c.label >= 0)
        c.label = -1, changed = true;
    changed_view[a] = changed;
  }
  std::vector<size_t> removed(views, 0);
  tbb::parallel_for(size_t{0}, views, [&](size_t a) {
    if (!changed_view[a]) return;
    RangeImage& ra = *ranges[a];
    const int before = cv::countNonZero(ra.confidence);
    decoders[a]->fill(&ra);
    removed[a] = static_cast<size_t>(before - cv::countNonZero(ra.confidence));
  });
  for (size_t n : removed)
    stats.pixels_removed += n;
  if (o.label_transfer && views > 1) {
    thread_local std::vector<cv::Mat> surface_kept;
    std::vector<cv::Mat>& surface = surface_kept;
    smoothSurfaces(ranges, o, surface);
    stats.transferred =
        labelFromOtherViews(decoders, ranges, decoders[0]->pattern(), o, surface, box);
  }
  if (o.pixels) stats.pixels_removed += carve(decoders, ranges, o, box);
  return stats;
}

size_t carveFreeSpace(const std::vector<const StripeDecoder*>& decoders,
                      const std::vector<RangeImage*>& ranges, const CrossCheckOptions& o) {
  return carve(decoders, ranges, o, surfaceBox(decoders, ranges, o));
}

}  // namespace handscan
