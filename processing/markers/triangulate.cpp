#include "processing/markers/triangulate.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace handscan {
namespace {

Eigen::Vector2d pixelOf(const PinholeModel& cam, const Eigen::Vector3d& x, double* depth) {
  const Eigen::Vector3d c = cam.toCamera(x);
  *depth = c.z();
  const Eigen::Vector2d d = cam.distort(c.head<2>() / c.z());
  return {cam.K(0, 0) * d.x() + cam.K(0, 1) * d.y() + cam.K(0, 2),
          cam.K(1, 1) * d.y() + cam.K(1, 2)};
}

Eigen::Vector2d normalised(const PinholeModel& cam, const Eigen::Vector2d& px) {
  const double y = (px.y() - cam.K(1, 2)) / cam.K(1, 1);
  const double x = (px.x() - cam.K(0, 2) - cam.K(0, 1) * y) / cam.K(0, 0);
  return cam.undistort({x, y});
}

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

Eigen::Vector3d triangulateLinear(const std::vector<const PinholeModel*>& cameras,
                                  const std::vector<Eigen::Vector2d>& pixels) {
  // Each view gives two rows of A X = 0 for the homogeneous point, from x × (R X + t) = 0 in
  // the camera's undistorted normalised coordinates.
  Eigen::MatrixXd A(2 * cameras.size(), 4);
  for (size_t k = 0; k < cameras.size(); ++k) {
    const PinholeModel& c = *cameras[k];
    const Eigen::Vector2d n = normalised(c, pixels[k]);
    Eigen::Matrix<double, 3, 4> P;
    P << c.R, c.t;
    A.row(2 * k) = n.x() * P.row(2) - P.row(0);
    A.row(2 * k + 1) = n.y() * P.row(2) - P.row(1);
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  return h.head<3>() / h(3);
}

double refinePoint(const std::vector<const PinholeModel*>& cameras,
                   const std::vector<Eigen::Vector2d>& pixels, Eigen::Vector3d* x,
                   Eigen::Matrix3d* covariance) {
  const size_t n = cameras.size();
  Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
  double sum2 = 0;
  for (int iter = 0; iter < 10; ++iter) {
    JtJ.setZero();
    Eigen::Vector3d Jtr = Eigen::Vector3d::Zero();
    sum2 = 0;
    for (size_t k = 0; k < n; ++k) {
      double depth;
      const Eigen::Vector2d p = pixelOf(*cameras[k], *x, &depth);
      const Eigen::Vector2d r = p - pixels[k];
      sum2 += r.squaredNorm();
      Eigen::Matrix<double, 2, 3> J;
      constexpr double h = 1e-4;  // mm: central differences are exact enough at this scale
      for (int a = 0; a < 3; ++a) {
        Eigen::Vector3d xp = *x, xm = *x;
        xp(a) += h;
        xm(a) -= h;
        double d1, d2;
        J.col(a) = (pixelOf(*cameras[k], xp, &d1) - pixelOf(*cameras[k], xm, &d2)) / (2 * h);
      }
      JtJ += J.transpose() * J;
      Jtr += J.transpose() * r;
    }
    const Eigen::Vector3d step = JtJ.ldlt().solve(-Jtr);
    *x += step;
    if (step.norm() < 1e-7) break;
  }
  // The residual after the last step.
  sum2 = 0;
  for (size_t k = 0; k < n; ++k) {
    double depth;
    sum2 += (pixelOf(*cameras[k], *x, &depth) - pixels[k]).squaredNorm();
  }
  const double rms = std::sqrt(sum2 / static_cast<double>(n));
  if (covariance) {
    // σ² (JᵀJ)⁻¹ with σ the per-coordinate residual, floored at the detector's ~0.05 px.
    const double dof = std::max<double>(1, 2.0 * static_cast<double>(n) - 3);
    const double sigma2 = std::max(sum2 / dof, 0.05 * 0.05);
    *covariance = sigma2 * JtJ.inverse();
  }
  return rms;
}

Triangulator::Triangulator(const RigCalibration& rig, TriangulateOptions options)
    : rig_(rig), options_(options) {
  const size_t n = rig_.cameras.size();
  neighbours_.resize(n);
  essential_.assign(n, std::vector<Eigen::Matrix3d>(n, Eigen::Matrix3d::Zero()));
  for (size_t a = 0; a < n; ++a) {
    const auto& A = rig_.cameras[a];
    std::vector<std::pair<double, int>> by_angle;
    for (size_t b = 0; b < n; ++b) {
      if (b == a) continue;
      const auto& B = rig_.cameras[b];
      const Eigen::Matrix3d R = B.R * A.R.transpose();
      const Eigen::Vector3d t = B.t - R * A.t;
      essential_[a][b] = skew(t) * R;  // essential matrix on normalised coordinates
      const double cosang = A.R.row(2).dot(B.R.row(2));
      // Nearby but not too close: a baseline below ~15° triangulates poorly.
      if (cosang < std::cos(15 * M_PI / 180)) by_angle.emplace_back(-cosang, static_cast<int>(b));
    }
    std::sort(by_angle.begin(), by_angle.end());
    for (size_t k = 0; k < by_angle.size() && static_cast<int>(k) < options_.neighbours; ++k)
      neighbours_[a].push_back(by_angle[k].second);
  }
}

bool Triangulator::accept(std::vector<std::pair<int, int>> views,
                          const std::vector<std::vector<Blob2D>>& det, Marker3D* out) const {
  std::vector<const PinholeModel*> cams;
  std::vector<Eigen::Vector2d> px;
  auto gather = [&] {
    cams.clear();
    px.clear();
    for (const auto& [c, i] : views) {
      cams.push_back(&rig_.cameras[static_cast<size_t>(c)]);
      const Blob2D& b = det[static_cast<size_t>(c)][static_cast<size_t>(i)];
      px.emplace_back(b.u, b.v);
    }
  };
  // Edge-on views out, when enough others see the point.
  const auto rounder = [&](const std::pair<int, int>& v) {
    return det[static_cast<size_t>(v.first)][static_cast<size_t>(v.second)].roundness >=
           options_.edge_on_roundness;
  };
  if (std::count_if(views.begin(), views.end(), rounder) >= options_.min_views)
    views.erase(
        std::remove_if(views.begin(), views.end(), [&](const auto& v) { return !rounder(v); }),
        views.end());
  while (static_cast<int>(views.size()) >= options_.min_views) {
    gather();
    Eigen::Vector3d x = triangulateLinear(cams, px);
    if (!x.allFinite()) return false;
    refinePoint(cams, px, &x);
    // The worst view goes if it is an outlier; then solve again without it.
    double worst = 0;
    size_t worst_k = 0;
    bool in_front = true;
    for (size_t k = 0; k < cams.size(); ++k) {
      double depth;
      const double e = (pixelOf(*cams[k], x, &depth) - px[k]).norm();
      in_front = in_front && depth > options_.min_depth_mm && depth < options_.max_depth_mm;
      if (e > worst) worst = e, worst_k = k;
    }
    if (!in_front) return false;
    if (worst > options_.outlier_px) {
      views.erase(views.begin() + static_cast<std::ptrdiff_t>(worst_k));
      continue;
    }
    out->position = x;
    out->residual_px = refinePoint(cams, px, &out->position, &out->covariance);
    out->views = std::move(views);
    return true;
  }
  return false;
}

std::vector<Marker3D> Triangulator::solve(const std::vector<std::vector<Blob2D>>& det,
                                          const std::vector<Eigen::Vector3d>& predicted) const {
  const size_t ncam = rig_.cameras.size();
  std::vector<std::vector<char>> used(ncam);
  std::vector<std::vector<Eigen::Vector2d>> norm(ncam);
  for (size_t c = 0; c < ncam && c < det.size(); ++c) {
    used[c].assign(det[c].size(), 0);
    for (const Blob2D& b : det[c])
      norm[c].push_back(normalised(rig_.cameras[c], {b.u, b.v}));
  }
  std::vector<Marker3D> out;
  auto claim = [&](Marker3D& m) {
    for (const auto& [c, i] : m.views)
      used[static_cast<size_t>(c)][static_cast<size_t>(i)] = 1;
    out.push_back(std::move(m));
  };
  // The nearest unused detection of camera c within `gate` px of where x projects, or -1.
  auto nearest = [&](size_t c, const Eigen::Vector3d& x, double gate) {
    double depth;
    const Eigen::Vector2d p = pixelOf(rig_.cameras[c], x, &depth);
    if (depth <= options_.min_depth_mm) return -1;
    int best = -1;
    double best_d2 = gate * gate;
    for (size_t i = 0; i < det[c].size(); ++i) {
      if (used[c][i]) continue;
      const double du = det[c][i].u - p.x(), dv = det[c][i].v - p.y();
      const double d2 = du * du + dv * dv;
      if (d2 < best_d2) best_d2 = d2, best = static_cast<int>(i);
    }
    return best;
  };

  // Tracking: per camera, predictions take their nearest detections, closest pairs first.
  if (!predicted.empty()) {
    std::vector<std::vector<std::pair<int, int>>> views(predicted.size());
    for (size_t c = 0; c < ncam && c < det.size(); ++c) {
      std::vector<std::tuple<double, int, int>> pairs;  // (distance², prediction, detection)
      for (size_t k = 0; k < predicted.size(); ++k) {
        double depth;
        const Eigen::Vector2d p = pixelOf(rig_.cameras[c], predicted[k], &depth);
        if (depth <= options_.min_depth_mm) continue;
        for (size_t i = 0; i < det[c].size(); ++i) {
          const double du = det[c][i].u - p.x(), dv = det[c][i].v - p.y();
          const double d2 = du * du + dv * dv;
          if (d2 < options_.track_gate_px * options_.track_gate_px)
            pairs.emplace_back(d2, static_cast<int>(k), static_cast<int>(i));
        }
      }
      std::sort(pairs.begin(), pairs.end());
      std::vector<char> taken_pred(predicted.size(), 0), taken_det(det[c].size(), 0);
      for (const auto& [d2, k, i] : pairs) {
        if (taken_pred[static_cast<size_t>(k)] || taken_det[static_cast<size_t>(i)]) continue;
        taken_pred[static_cast<size_t>(k)] = taken_det[static_cast<size_t>(i)] = 1;
        views[static_cast<size_t>(k)].emplace_back(static_cast<int>(c), i);
      }
    }
    for (size_t k = 0; k < predicted.size(); ++k) {
      Marker3D m;
      if (accept(views[k], det, &m)) {
        m.track = static_cast<int>(k);
        claim(m);
      }
    }
  }

  // Search among what is left: epipolar pairs of neighbouring cameras, kept when enough
  // cameras agree; the best-supported points first, so that a ghost cannot take a detection.
  for (int need : {std::max(6, options_.search_min_views), std::max(4, options_.search_min_views),
                   options_.search_min_views}) {
    for (size_t a = 0; a < ncam && a < det.size(); ++a) {
      const PinholeModel& A = rig_.cameras[a];
      for (int bi : neighbours_[a]) {
        const auto b = static_cast<size_t>(bi);
        if (b >= det.size()) continue;
        const Eigen::Matrix3d& E = essential_[a][b];
        const double fb = rig_.cameras[b].K(0, 0);
        for (size_t i = 0; i < det[a].size(); ++i) {
          if (used[a][i]) continue;
          const Eigen::Vector3d line = E * norm[a][i].homogeneous();
          const double scale = fb / std::hypot(line.x(), line.y());
          for (size_t j = 0; j < det[b].size() && !used[a][i]; ++j) {
            if (used[b][j]) continue;
            if (std::abs(line.dot(norm[b][j].homogeneous())) * scale > options_.epipolar_px)
              continue;
            const Eigen::Vector3d x = triangulateLinear(
                {&A, &rig_.cameras[b]}, {Eigen::Vector2d(det[a][i].u, det[a][i].v),
                                         Eigen::Vector2d(det[b][j].u, det[b][j].v)});
            if (!x.allFinite()) continue;
            std::vector<std::pair<int, int>> views = {{static_cast<int>(a), static_cast<int>(i)},
                                                      {bi, static_cast<int>(j)}};
            for (size_t c = 0; c < ncam && c < det.size(); ++c) {
              if (c == a || c == b) continue;
              const int k = nearest(c, x, options_.support_px);
              if (k >= 0) views.emplace_back(static_cast<int>(c), k);
            }
            if (static_cast<int>(views.size()) < need) continue;
            Marker3D m;
            if (accept(views, det, &m) && static_cast<int>(m.views.size()) >= need) claim(m);
          }
        }
      }
    }
  }
  // One marker found twice (two predictions splitting its views between them, or a track and
  // a search): merge the views, one detection per camera, and solve again.
  for (size_t i = 0; i < out.size(); ++i)
    for (size_t j = i + 1; j < out.size(); ++j) {
      if ((out[i].position - out[j].position).norm() > options_.merge_mm) continue;
      std::vector<std::pair<int, int>> views = out[i].views;
      for (const auto& v : out[j].views)
        if (std::none_of(views.begin(), views.end(),
                         [&](const auto& w) { return w.first == v.first; }))
          views.push_back(v);
      Marker3D m;
      if (accept(views, det, &m)) {
        m.track = out[i].track >= 0 ? out[i].track : out[j].track;
        out[i] = std::move(m);
      }
      out.erase(out.begin() + static_cast<std::ptrdiff_t>(j));
      j = i;  // compare the merged point with everything again
    }
  return out;
}

}  // namespace handscan
