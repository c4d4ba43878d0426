#include "processing/calibration/projector_solver.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <thread>

#include "core/lens.h"
#include "processing/calibration/pose_parameters.h"
#include "processing/calibration/statistics.h"

namespace handscan::calib {
namespace {
using detail::median;
using detail::Pose;

// The rectangle [lo, hi] of the board's plane (board frame, mm) as an image polygon, its edges
// sampled so that the camera's distortion bends them. False when a point is behind.
bool boardPolygon(const PinholeModel& cam, const Eigen::Isometry3d& world_from_board,
                  const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                  std::vector<cv::Point>* out) {
  out->clear();
  for (const Eigen::Vector2d& ab : rectangleOutline(lo, hi, 32)) {
    const auto px = cam.project(world_from_board * Eigen::Vector3d(ab.x(), ab.y(), 0));
    if (!px) return false;
    out->emplace_back(static_cast<int>(std::lround(px->x() * 16)),
                      static_cast<int>(std::lround(px->y() * 16)));
  }
  return true;
}

// The white margin of the board in the image: the paper less its edge, less the squares.
cv::Mat marginMask(const PinholeModel& cam, const Eigen::Isometry3d& world_from_board,
                   const BoardSpec& b, double clearance) {
  const double m = b.margin_mm;
  std::vector<cv::Point> outer, inner;
  if (!boardPolygon(cam, world_from_board, Eigen::Vector2d::Constant(-m + clearance),
                    Eigen::Vector2d(b.widthMm() + m - clearance, b.heightMm() + m - clearance),
                    &outer) ||
      !boardPolygon(cam, world_from_board, Eigen::Vector2d::Constant(-clearance),
                    Eigen::Vector2d(b.widthMm() + clearance, b.heightMm() + clearance), &inner))
    return {};
  cv::Mat mask = cv::Mat::zeros(cam.height, cam.width, CV_8U);
  cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{outer}, cv::Scalar(255), cv::LINE_8, 4);
  cv::fillPoly(mask, std::vector<std::vector<cv::Point>>{inner}, cv::Scalar(0), cv::LINE_8, 4);
  return mask;
}

// A world point's distorted normalised coordinates in the projector (pose q, t; radial k1, k2
// and the nominal's p1, p2, k3), OpenCV's model.
template <typename T>
void projectorDistorted(const Eigen::Vector3d& X, const T* q, const T* t, const T* k, double p1,
                        double p2, double k3, T* xd, T* yd) {
  const T xw[3] = {T(X.x()), T(X.y()), T(X.z())};
  T xp[3];
  ceres::QuaternionRotatePoint(q, xw, xp);
  for (int i = 0; i < 3; ++i)
    xp[i] += t[i];
  const LensDistortion<T> lens{k[0], k[1], T(p1), T(p2), T(k3)};
  lens.apply(xp[0] / xp[2], xp[1] / xp[2], xd, yd);
}

// The projector column of a world point; fy, cy play no part.
struct ColumnResidual {
  Eigen::Vector3d X;
  double column;
  double p1, p2, k3;

  template <typename T>
  bool operator()(const T* q, const T* t, const T* f, const T* c, const T* k, T* r) const {
    T xd, yd;
    projectorDistorted(X, q, t, k, p1, p2, k3, &xd, &yd);
    r[0] = f[0] * xd + c[0] - T(column);
    return true;
  }
};

// The projector row of a world point, for the pattern's edges: fy is fx × `aspect` × `s` (s
// stays 1 unless both edges are seen).
struct RowResidual {
  Eigen::Vector3d X;
  double row;
  double aspect, p1, p2, k3;

  template <typename T>
  bool operator()(const T* q, const T* t, const T* f, const T* cy, const T* k, const T* s,
                  T* r) const {
    T xd, yd;
    projectorDistorted(X, q, t, k, p1, p2, k3, &xd, &yd);
    r[0] = T(aspect) * f[0] * s[0] * yd + cy[0] - T(row);
    return true;
  }
};

// One colour channel of a frame at (u, v), bilinear on that channel's own pixels: the Bayer
// mosaic's red (even, even) or blue (odd, odd) sites, or a BGR image's plane. NaN outside.
double channelAt(const cv::Mat& img, int colour, double u, double v) {
  const bool red = colour != 1;
  double gx = u, gy = v;
  int step = 1, off = 0, plane = 0;
  if (img.channels() == 1) {
    step = 2;
    off = red ? 0 : 1;
    gx = (u - off) / 2;
    gy = (v - off) / 2;
  } else {
    plane = red ? 2 : 0;
  }
  const int x0 = static_cast<int>(std::floor(gx)), y0 = static_cast<int>(std::floor(gy));
  const int nx = (img.cols - off + step - 1) / step, ny = (img.rows - off + step - 1) / step;
  if (x0 < 0 || y0 < 0 || x0 + 1 >= nx || y0 + 1 >= ny) return std::nan("");
  auto at = [&](int i, int j) {
    const int x = off + step * i, y = off + step * j;
    return img.channels() == 1 ? double(img.at<uint8_t>(y, x))
                               : double(img.at<cv::Vec3b>(y, x)[plane]);
  };
  const double fx = gx - x0, fy = gy - y0;
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
         fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

// Where a stripe's light ends past the end centre `end` of its curve, `inner` a centre a few
// lines back: along the stripe, half-way from its lit level to the dark beyond, sub-pixel.
// Nothing when the light does not fall off there (the curve ended for another reason), or when
// the profile leaves the margin's mask.
std::optional<Eigen::Vector2d> stripeEnd(const cv::Mat& img, const cv::Mat& mask,
                                         const StripeCentre& end, const StripeCentre& inner) {
  Eigen::Vector2d dir(end.u - inner.u, end.v - inner.v);
  if (dir.norm() < 2) return std::nullopt;
  dir.normalize();
  const Eigen::Vector2d p0(end.u, end.v);
  constexpr double kStep = 0.25, kFrom = -10, kTo = 16;
  std::vector<double> s, value;
  for (double t = kFrom; t <= kTo; t += kStep) {
    const Eigen::Vector2d p = p0 + t * dir;
    const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
    if (x < 0 || y < 0 || x >= mask.cols || y >= mask.rows || mask.at<uint8_t>(y, x) == 0)
      return std::nullopt;
    const double c = channelAt(img, end.colour, p.x(), p.y());
    if (!std::isfinite(c)) return std::nullopt;
    s.push_back(t);
    value.push_back(c);
  }
  // The steepest fall past the last centre, then the lit and dark levels on either side of it
  // (the curve may end a line or two before the light does).
  const int n = static_cast<int>(s.size()), w = static_cast<int>(2 / kStep);
  int fall = -1;
  double steepest = 0;
  for (int i = w; i + w < n; ++i)
    if (s[static_cast<size_t>(i)] > -2 &&
        value[static_cast<size_t>(i - w)] - value[static_cast<size_t>(i + w)] > steepest) {
      steepest = value[static_cast<size_t>(i - w)] - value[static_cast<size_t>(i + w)];
      fall = i;
    }
  if (fall < 0) return std::nullopt;
  const double sf = s[static_cast<size_t>(fall)];
  std::vector<double> lit, dark;
  for (int i = 0; i < n; ++i) {
    const double d = s[static_cast<size_t>(i)] - sf;
    if (d >= -7 && d <= -3) lit.push_back(value[static_cast<size_t>(i)]);
    if (d >= 3 && d <= 7) dark.push_back(value[static_cast<size_t>(i)]);
  }
  if (lit.size() < 8 || dark.size() < 8) return std::nullopt;
  const double top = median(lit), low = median(dark);
  if (top - low < 30 || low > 0.3 * top) return std::nullopt;
  const double half = 0.5 * (top + low);
  for (int i = 0; i < n; ++i) {
    const double d = s[static_cast<size_t>(i)] - sf;
    if (d >= 3 && value[static_cast<size_t>(i)] > half) return std::nullopt;  // lit again
  }
  // The half-way crossing nearest the fall: back from it, else on from it, within 3 px.
  auto crossing = [&](int i) -> std::optional<Eigen::Vector2d> {
    const double hi = value[static_cast<size_t>(i - 1)], lo = value[static_cast<size_t>(i)];
    if (hi < half || lo >= half) return std::nullopt;
    return p0 + (s[static_cast<size_t>(i - 1)] + kStep * (hi - half) / (hi - lo)) * dir;
  };
  for (int i = fall; i > 0 && s[static_cast<size_t>(i)] - sf > -3; --i)
    if (const auto p = crossing(i)) return p;
  for (int i = fall + 1; i < n && s[static_cast<size_t>(i)] - sf < 3; ++i)
    if (const auto p = crossing(i)) return p;
  return std::nullopt;
}

}  // namespace

ProjectorCapture collectProjectorObservations(const store::Recording& rec, const BoardSpec& board,
                                              const CalibrationResult& cams,
                                              const PinholeModel& projector,
                                              const StripePattern& pattern,
                                              const ProjectorCaptureOptions& o,
                                              const std::function<void(int, int)>& progress) {
  ProjectorCapture out;
  const auto& sets = rec.sets();
  std::vector<size_t> lit;
  for (size_t k = 0; k < sets.size(); ++k)
    if (sets[k].projector_lit) lit.push_back(k);
  if (lit.empty()) return out;
  const double m = board.margin_mm, c = o.clearance_mm;
  const std::string narrow = m < 2 * c + 10 ? "the board's margin (" + std::to_string(m) +
                                                  " mm) is too narrow to decode stripes on"
                                            : "";
  // The scanner cameras that were calibrated, and where the recording keeps their frames.
  struct Scanner {
    int rig_index = 0;
    size_t recording_index = 0;
    std::unique_ptr<StripeDecoder> decoder;
  };
  std::vector<Scanner> scanners;
  for (size_t i = 0; i < cams.rig.cameras.size(); ++i) {
    const auto& c = cams.rig.cameras[i];
    if (c.role != CameraRole::kScanner) continue;
    const auto it = std::find(rec.cameras().begin(), rec.cameras().end(), c.name);
    if (it == rec.cameras().end()) continue;
    Scanner s;
    s.rig_index = static_cast<int>(i);
    s.recording_index = static_cast<size_t>(it - rec.cameras().begin());
    s.decoder = std::make_unique<StripeDecoder>(c, projector, pattern, o.decode);
    scanners.push_back(std::move(s));
  }
  const double bw = board.widthMm(), bh = board.heightMm();
  auto inMargin = [&](double a, double b) {
    const bool paper = a >= -m + c && a <= bw + m - c && b >= -m + c && b <= bh + m - c;
    const bool squares = a >= -c && a <= bw + c && b >= -c && b <= bh + c;
    return paper && !squares;
  };
  for (size_t n = 0; n < lit.size(); ++n) {
    const int k = static_cast<int>(lit[n]);
    ProjectorSet ps;
    ps.frame_set = k;
    const auto board_it = cams.world_from_board.find(k - 1);
    if (!sets[static_cast<size_t>(k)].has_frames) {
      ps.problem = "no frames (" + sets[static_cast<size_t>(k)].cause + ")";
    } else if (k == 0 || sets[static_cast<size_t>(k - 1)].projector_lit ||
               board_it == cams.world_from_board.end()) {
      ps.problem =
          "no room-lit frame set just before it with the board's pose solved (the board must be "
          "recorded in the room's light, then held still while the projector casts)";
    } else if (!narrow.empty()) {
      ps.problem = narrow;
    } else {
      ps.board_set = k - 1;
      const Eigen::Isometry3d T = board_it->second;
      const Eigen::Isometry3d board_from_world = T.inverse();
      const Eigen::Vector3d normal = T.linear().col(2), origin = T.translation();
      std::vector<std::string> unreadable;  // a torn or corrupt record: that camera is skipped
      const std::vector<cv::Mat> images = rec.images(sets[static_cast<size_t>(k)], &unreadable);
      std::vector<std::vector<ProjectorObservation>> found(scanners.size());
      std::vector<std::vector<ProjectorEdgePoint>> edges(scanners.size());
      tbb::parallel_for(size_t{0}, scanners.size(), [&](size_t si) {
        const Scanner& s = scanners[si];
        const cv::Mat& image = images[s.recording_index];
        const auto& cam = cams.rig.cameras[static_cast<size_t>(s.rig_index)];
        if (image.empty() || image.cols != cam.width || image.rows != cam.height) return;
        // The printed side must face the camera.
        if ((cam.center() - origin).dot(normal) >= 0) return;
        const cv::Mat mask = marginMask(cam, T, board, c);
        if (mask.empty() || cv::countNonZero(mask) == 0) return;
        cv::Mat masked;
        if (image.channels() == 3)
          cv::cvtColor(image, masked, cv::COLOR_BGR2RGB);
        else
          masked = image.clone();
        masked.setTo(cv::Scalar::all(0), mask == 0);
        const RangeImage range =
            s.decoder->decode(masked.data, masked.cols, masked.rows,
                              masked.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8);
        std::vector<ProjectorObservation> v;
        const Eigen::Vector3d C = cam.center();
        // The board's point seen at pixel (u, v), if it lies on the margin.
        auto onMargin = [&](double u, double vv) -> std::optional<Eigen::Vector3d> {
          const Eigen::Vector3d d = cam.pixelRay(u, vv);
          const double denom = normal.dot(d);
          if (std::abs(denom) < 1e-6) return std::nullopt;
          const double along = normal.dot(origin - C) / denom;
          if (along <= 0) return std::nullopt;
          const Eigen::Vector3d X = C + along * d;
          const Eigen::Vector3d ab = board_from_world * X;
          if (!inMargin(ab.x(), ab.y())) return std::nullopt;
          return X;
        };
        std::map<int, std::vector<const StripeCentre*>> curves;
        for (const auto& centre : range.centres) {
          if (centre.label < 0) continue;
          curves[centre.curve].push_back(&centre);
          if (const auto X = onMargin(centre.u, centre.v))
            v.push_back({*X, pattern.stripeCenter(centre.label), k, s.rig_index});
        }
        // Both ends of every labelled curve long enough to give its direction.
        std::vector<ProjectorEdgePoint> e;
        for (auto& [id, cs] : curves) {
          if (id < 0 || cs.size() < 6) continue;
          std::sort(cs.begin(), cs.end(),
                    [](const StripeCentre* a, const StripeCentre* b) { return a->line < b->line; });
          const std::pair<const StripeCentre*, const StripeCentre*> ends[2] = {
              {cs.front(), cs[4]}, {cs.back(), cs[cs.size() - 5]}};
          for (const auto& [end, inner] : ends)
            if (const auto px = stripeEnd(image, mask, *end, *inner))
              if (const auto X = onMargin(px->x(), px->y())) e.push_back({*X, k, s.rig_index});
        }
        edges[si] = std::move(e);
        if (static_cast<int>(v.size()) > o.max_centres_per_view) {
          std::vector<ProjectorObservation> even;
          const double step = double(v.size()) / o.max_centres_per_view;
          for (int i = 0; i < o.max_centres_per_view; ++i)
            even.push_back(v[static_cast<size_t>(i * step)]);
          v.swap(even);
        }
        found[si] = std::move(v);
      });
      for (size_t si = 0; si < found.size(); ++si) {
        const auto& v = found[si];
        if (v.empty()) continue;
        ++ps.views;
        ps.observations += static_cast<int>(v.size());
        out.observations.insert(out.observations.end(), v.begin(), v.end());
        ps.edge_points += static_cast<int>(edges[si].size());
        out.edges.insert(out.edges.end(), edges[si].begin(), edges[si].end());
      }
      if (ps.observations == 0)
        ps.problem = "no scanner camera decoded stripes on the board's margin";
      for (const auto& u : unreadable) {
        if (!ps.problem.empty()) ps.problem.append("; ");
        ps.problem.append(u);
      }
    }
    out.sets.push_back(ps);
    if (progress) progress(static_cast<int>(n + 1), static_cast<int>(lit.size()));
  }
  return out;
}

int ProjectorCalibration::setsUsed() const {
  return static_cast<int>(
      std::count_if(sets.begin(), sets.end(), [](const ProjectorSetFit& f) { return f.used; }));
}

ProjectorCalibration calibrateProjector(const ProjectorCapture& capture,
                                        const PinholeModel& nominal,
                                        const ProjectorCalibrationOptions& o) {
  const auto& obs = capture.observations;
  std::map<int, int> per_set;
  for (const auto& p : obs)
    ++per_set[p.frame_set];
  if (static_cast<int>(per_set.size()) < o.min_sets ||
      static_cast<int>(obs.size()) < o.min_observations)
    throw std::invalid_argument(
        "projector: " + std::to_string(per_set.size()) + " projector-lit frame sets with " +
        std::to_string(obs.size()) + " decoded stripe centres; at least " +
        std::to_string(o.min_sets) + " sets and " + std::to_string(o.min_observations) +
        " centres are needed (record the board facing the projector at more places, each in "
        "the room's light and then lit by the projector)");

  Pose pose = Pose::from(Eigen::Isometry3d(Eigen::Translation3d(nominal.t) *
                                           Eigen::Quaterniond(nominal.R).normalized()));
  double f = nominal.K(0, 0), cx = nominal.K(0, 2), cy = nominal.K(1, 2);
  const double aspect = nominal.K(1, 1) / nominal.K(0, 0);
  double fy_scale = 1;
  bool fit_fy = false;  // both edges seen: fy is fitted too
  std::array<double, 2> k{nominal.dist(0), nominal.dist(1)};
  const double p1 = nominal.dist(2), p2 = nominal.dist(3), k3 = nominal.dist(4);
  std::vector<bool> inlier(obs.size(), true);
  std::map<int, bool> set_used;
  for (const auto& [s, n] : per_set)
    set_used[s] = true;
  // Edge points with the row they are taken to lie on (NaN: none).
  const auto& edges = capture.edges;
  std::vector<double> edge_row(edges.size(), std::nan(""));

  auto build = [&](ceres::Problem& problem, bool robust, bool rows) {
    int n = 0;
    for (size_t i = 0; i < obs.size(); ++i) {
      if (!inlier[i] || !set_used[obs[i].frame_set]) continue;
      auto* cost = new ceres::AutoDiffCostFunction<ColumnResidual, 1, 4, 3, 1, 1, 2>(
          new ColumnResidual{obs[i].world, obs[i].column, p1, p2, k3});
      problem.AddResidualBlock(cost, robust ? new ceres::HuberLoss(0.5) : nullptr, pose.q.data(),
                               pose.t.data(), &f, &cx, k.data());
      ++n;
    }
    if (rows)
      for (size_t i = 0; i < edges.size(); ++i) {
        if (!std::isfinite(edge_row[i])) continue;
        auto* cost = new ceres::AutoDiffCostFunction<RowResidual, 1, 4, 3, 1, 1, 2, 1>(
            new RowResidual{edges[i].world, edge_row[i], aspect, p1, p2, k3});
        problem.AddResidualBlock(cost, robust ? new ceres::HuberLoss(0.5) : nullptr, pose.q.data(),
                                 pose.t.data(), &f, &cy, k.data(), &fy_scale);
      }
    if (rows && !fit_fy && problem.HasParameterBlock(&fy_scale))
      problem.SetParameterBlockConstant(&fy_scale);
    problem.SetManifold(pose.q.data(), new ceres::QuaternionManifold);
    // Without rows the centre's position along the stripes is not observable: t.y stays.
    if (!rows) problem.SetManifold(pose.t.data(), new ceres::SubsetManifold(3, {1}));
    return n;
  };
  auto residual = [&](size_t i) {
    double r = 0;
    ColumnResidual{obs[i].world, obs[i].column, p1, p2, k3}(pose.q.data(), pose.t.data(), &f, &cx,
                                                            k.data(), &r);
    return r;
  };
  auto edgeResidual = [&](size_t i, double row) {
    double r = 0;
    RowResidual{edges[i].world, row, aspect, p1, p2, k3}(pose.q.data(), pose.t.data(), &f, &cy,
                                                         k.data(), &fy_scale, &r);
    return r;
  };
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 200;
  so.num_threads = static_cast<int>(std::thread::hardware_concurrency());
  so.function_tolerance = 1e-14;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-14;
  auto solve = [&](ceres::Problem& problem, const char* what) {
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (!summary.IsSolutionUsable())
      throw std::runtime_error(std::string("projector: ") + what + " failed: " + summary.message);
  };

  ProjectorCalibration res;
  {
    ceres::Problem problem;
    build(problem, true, false);
    solve(problem, "the first solve");
  }
  // Every centre's residual, and the inliers' sum of squares and count per set.
  auto residuals = [&] {
    std::vector<double> r(obs.size());
    for (size_t i = 0; i < obs.size(); ++i)
      r[i] = residual(i);
    return r;
  };
  auto perSet = [&](const std::vector<double>& r) {
    std::map<int, std::pair<double, int>> sums;
    for (size_t i = 0; i < obs.size(); ++i) {
      if (!inlier[i]) continue;
      auto& s = sums[obs[i].frame_set];
      s.first += r[i] * r[i];
      ++s.second;
    }
    return sums;
  };
  // Outliers (a stripe read as its neighbour is a period off), then sets that fit badly as a
  // whole: the board moved between its room-lit and its projector-lit frame set.
  const std::vector<double> robust = residuals();
  for (size_t i = 0; i < obs.size(); ++i)
    if (std::abs(robust[i]) > o.outlier_px) {
      inlier[i] = false;
      ++res.dropped;
    }
  const auto set_sum = perSet(robust);
  std::vector<double> set_rms;
  for (const auto& [s, sum] : set_sum)
    set_rms.push_back(std::sqrt(sum.first / std::max(sum.second, 1)));
  const double typical = median(set_rms);
  for (const auto& [s, n] : per_set) {
    const auto it = set_sum.find(s);
    const double rms = it == set_sum.end() ? 0 : std::sqrt(it->second.first / it->second.second);
    if (it == set_sum.end() || rms > o.set_outlier * typical) {
      set_used[s] = false;
      res.warnings.push_back("projector: frame set " + std::to_string(s) + " left out: RMS " +
                             std::to_string(rms) + " px against a median set's " +
                             std::to_string(typical) +
                             " px (the board moved, or its stripes were misread)");
    }
  }
  {
    ceres::Problem problem;
    res.observations = build(problem, false, false);
    if (res.observations < o.min_observations)
      throw std::invalid_argument("projector: only " + std::to_string(res.observations) +
                                  " stripe centres fit; " + std::to_string(o.min_observations) +
                                  " are needed");
    solve(problem, "the solve");
  }

  // The pattern's edges: stripe ends that the columns' fit puts near the top or bottom row.
  const double top = -0.5, bottom = nominal.height - 0.5;
  auto classify = [&](double window) {
    std::map<int, int> sets;
    int n = 0;
    for (size_t i = 0; i < edges.size(); ++i) {
      edge_row[i] = std::nan("");
      if (!set_used[edges[i].frame_set]) continue;
      for (const double row : {top, bottom})
        if (std::abs(edgeResidual(i, row)) < window) {
          edge_row[i] = row;
          ++sets[edges[i].frame_set];
          ++n;
        }
    }
    res.edge_sets = static_cast<int>(sets.size());
    return n;
  };
  res.rows = classify(o.edge_window_rows) >= o.min_edge_points && res.edge_sets >= o.min_edge_sets;
  // Both edges, each well seen: fy is fitted too (one edge fixes only cy and the centre).
  auto onEach = [&](double row) {
    return std::count(edge_row.begin(), edge_row.end(), row) >= o.min_edge_points / 2;
  };
  fit_fy = res.rows && onEach(top) && onEach(bottom);
  // What the columns alone gave, for when too few edge points survive their outliers.
  const Pose column_pose = pose;
  const double column_f = f, column_cx = cx;
  const std::array<double, 2> column_k = k;
  if (res.rows) {
    {
      ceres::Problem problem;
      build(problem, true, true);
      solve(problem, "the solve with the pattern's edges");
    }
    for (size_t i = 0; i < edges.size(); ++i)
      if (std::isfinite(edge_row[i]) &&
          std::abs(edgeResidual(i, edge_row[i])) > o.edge_outlier_rows) {
        edge_row[i] = std::nan("");
        ++res.edge_dropped;
      }
    std::map<int, int> sets;
    for (size_t i = 0; i < edges.size(); ++i)
      if (std::isfinite(edge_row[i])) {
        ++res.edge_points;
        ++sets[edges[i].frame_set];
      }
    res.edge_sets = static_cast<int>(sets.size());
    res.rows = res.edge_points >= o.min_edge_points && res.edge_sets >= o.min_edge_sets;
    if (!res.rows) {  // back to the columns' fit: t.y, cy and fy stay the nominal's
      pose = column_pose;
      f = column_f;
      cx = column_cx;
      k = column_k;
      cy = nominal.K(1, 2);
      fy_scale = 1;
      fit_fy = false;
    }
  }
  ceres::Problem problem;
  if (res.rows) {
    build(problem, false, true);
    solve(problem, "the solve with the pattern's edges");
    double e2 = 0;
    for (size_t i = 0; i < edges.size(); ++i)
      if (std::isfinite(edge_row[i])) e2 += std::pow(edgeResidual(i, edge_row[i]), 2);
    res.edge_rms_rows = std::sqrt(e2 / res.edge_points);
    res.fy_fitted = fit_fy;
    res.held = fit_fy ? "p1, p2, k3" : "fy (fx × the nominal's aspect ratio), p1, p2, k3";
  } else {
    build(problem, false, false);
    res.edge_points = 0;
    res.held =
        "the centre's position along the stripes (projector y), fy, cy, p1, p2, k3 (too few "
        "stripe ends on the pattern's top or bottom edge: " +
        std::to_string(std::count_if(edge_row.begin(), edge_row.end(),
                                     [](double r) { return std::isfinite(r); })) +
        " from " + std::to_string(res.edge_sets) + " frame sets)";
    res.warnings.push_back(
        "projector: its position along the stripes is the nominal's: hold the board where it "
        "catches the pattern's top or bottom edge on its white margin");
  }

  // Figures per set and overall.
  const auto fit = perSet(residuals());
  double sum2 = 0;
  for (const auto& [set, sum] : fit)
    if (set_used[set]) sum2 += sum.first;
  res.rms_px = std::sqrt(sum2 / std::max(res.observations, 1));
  for (const auto& [s, n] : per_set) {
    ProjectorSetFit sf;
    sf.frame_set = s;
    sf.used = set_used[s];
    const auto it = fit.find(s);
    if (it != fit.end()) {
      sf.observations = it->second.second;
      sf.rms_px = std::sqrt(it->second.first / it->second.second);
    }
    res.sets.push_back(sf);
  }

  PinholeModel& p = res.projector;
  p = nominal;
  const Eigen::Isometry3d T = pose.iso();
  p.R = T.linear();
  p.t = T.translation();
  p.K(0, 0) = f;
  p.K(1, 1) = f * aspect * fy_scale;
  p.K(0, 2) = cx;
  if (res.rows) p.K(1, 2) = cy;
  p.dist(0) = k[0];
  p.dist(1) = k[1];

  if (o.uncertainty) {
    ceres::Covariance::Options co;
    co.num_threads = so.num_threads;
    co.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance cov(co);
    const std::vector<std::pair<const double*, const double*>> blocks = {
        {pose.q.data(), pose.q.data()},
        {pose.q.data(), pose.t.data()},
        {pose.t.data(), pose.t.data()}};
    if (cov.Compute(blocks, &problem)) {
      Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Sqq;
      Eigen::Matrix3d Sqt = Eigen::Matrix3d::Zero(), Stt = Eigen::Matrix3d::Zero();
      cov.GetCovarianceBlockInTangentSpace(pose.q.data(), pose.q.data(), Sqq.data());
      if (res.rows) {
        Eigen::Matrix<double, 3, 3, Eigen::RowMajor> a, b;
        cov.GetCovarianceBlockInTangentSpace(pose.q.data(), pose.t.data(), a.data());
        cov.GetCovarianceBlockInTangentSpace(pose.t.data(), pose.t.data(), b.data());
        Sqt = a;
        Stt = b;
      } else {
        // t's tangent is (t.x, t.z): t.y is held.
        Eigen::Matrix<double, 3, 2, Eigen::RowMajor> a;
        Eigen::Matrix<double, 2, 2, Eigen::RowMajor> b;
        cov.GetCovarianceBlockInTangentSpace(pose.q.data(), pose.t.data(), a.data());
        cov.GetCovarianceBlockInTangentSpace(pose.t.data(), pose.t.data(), b.data());
        const int free[2] = {0, 2};
        for (int i = 0; i < 2; ++i) {
          Sqt.col(free[i]) = a.col(i);
          for (int j = 0; j < 2; ++j)
            Stt(free[i], free[j]) = b(i, j);
        }
      }
      const int n = res.observations + res.edge_points;
      const int params = (res.rows ? 3 + 3 + 1 + 2 + 2 + (fit_fy ? 1 : 0) : 3 + 2 + 1 + 1 + 2);
      double s2 = res.rms_px * res.rms_px * res.observations;
      if (res.rows) s2 += res.edge_rms_rows * res.edge_rms_rows * res.edge_points;
      const double variance = s2 / std::max(1, n - params);
      // Without rows the centre's spread along the stripes is the held component's.
      const Eigen::Vector3d along = p.R.row(1).transpose();
      const Eigen::Matrix3d P =
          res.rows ? Eigen::Matrix3d::Identity()
                   : Eigen::Matrix3d(Eigen::Matrix3d::Identity() - along * along.transpose());
      res.sigma_center_mm =
          detail::largestSigma(variance * P * detail::centerCovariance(T, Sqq, Sqt, Stt) * P);
      res.sigma_rotation_deg = 2 * detail::largestSigma(variance * Sqq) * 180.0 / M_PI;
    } else {
      res.warnings.push_back("projector: its uncertainty could not be computed");
    }
  }
  return res;
}

}  // namespace handscan::calib
