#include "processing/calibration/rig_solver.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/calib3d.hpp>
#include <stdexcept>
#include <thread>

#include "core/lens.h"
#include "core/rigid.h"
#include "processing/calibration/pose_parameters.h"

namespace handscan::calib {
namespace {
using detail::Pose;

constexpr int kGridX = 16, kGridY = 12;

// fx fy cx cy k1 k2 p1 p2 k3, the order of rig.yaml's K and dist.
using Intrinsics = std::array<double, 9>;

// The pixel of a board corner: board → world → camera → OpenCV distortion → pixel.
struct CornerResidual {
  Eigen::Vector3d X;
  Eigen::Vector2d px;

  template <typename T>
  bool operator()(const T* intr, const T* cam_q, const T* cam_t, const T* board_q, const T* board_t,
                  T* r) const {
    const T xb[3] = {T(X.x()), T(X.y()), T(X.z())};
    T xw[3], xc[3];
    ceres::QuaternionRotatePoint(board_q, xb, xw);
    for (int i = 0; i < 3; ++i)
      xw[i] += board_t[i];
    ceres::QuaternionRotatePoint(cam_q, xw, xc);
    for (int i = 0; i < 3; ++i)
      xc[i] += cam_t[i];
    T xd, yd;
    LensDistortion<T>::from(intr + 4).apply(xc[0] / xc[2], xc[1] / xc[2], &xd, &yd);
    r[0] = intr[0] * xd + intr[2] - T(px.x());
    r[1] = intr[1] * yd + intr[3] - T(px.y());
    return true;
  }
};

struct View {
  int camera, frame_set;
  const BoardDetection* detection;
  Eigen::Isometry3d camera_from_board;  // from the intrinsics' own fit
  std::vector<bool> inlier;
};

Intrinsics fromCv(const cv::Mat& K, const cv::Mat& dist) {
  Intrinsics in{};
  in[0] = K.at<double>(0, 0);
  in[1] = K.at<double>(1, 1);
  in[2] = K.at<double>(0, 2);
  in[3] = K.at<double>(1, 2);
  for (int i = 0; i < 5; ++i)
    in[static_cast<size_t>(4 + i)] = dist.at<double>(i);
  return in;
}

Eigen::Isometry3d fromRvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j)
      T.linear()(i, j) = R.at<double>(i, j);
    T.translation()(i) = tvec.at<double>(i);
  }
  return T;
}

// Corners in a line, or bunched in one square, fix no camera pose: the view is left out unless
// its corners spread over at least a square in both directions of the board.
bool spansTheBoard(const CharucoBoard& board, const BoardDetection& d) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int id : d.ids)
    mean += board.corner(id).head<2>();
  mean /= static_cast<double>(d.ids.size());
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  for (int id : d.ids) {
    const Eigen::Vector2d e = board.corner(id).head<2>() - mean;
    cov += e * e.transpose();
  }
  cov /= static_cast<double>(d.ids.size());
  const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(cov).eigenvalues()(0);
  return std::sqrt(std::max(smallest, 0.0)) >= 0.5 * board.spec().square_mm;
}

}  // namespace

Eigen::Matrix3d tableUp() {
  return Eigen::Vector3d(1, -1, -1).asDiagonal();
}

bool CalibrationResult::complete() const {
  return std::all_of(cameras.begin(), cameras.end(),
                     [](const CameraQuality& c) { return c.calibrated; });
}

namespace {

// What a camera's predicted standard deviations mean for the user, when one exceeds its goal:
// which, and how many views would bring both within (σ falls as 1/√views); empty otherwise.
std::string sigmaProblem(const CameraQuality& q, const CalibrationOptions& o) {
  const double centre = q.sigma_center_mm / o.max_sigma_center_mm,
               orientation = q.sigma_rotation_deg / o.max_sigma_rotation_deg;
  const double over = std::max(centre, orientation);
  if (!(over > 1) || q.views <= 0) return {};
  const int need = static_cast<int>(std::ceil(q.views * over * over));
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "predicted σ of the centre %.3g mm (goal %.3g mm) and of the orientation %.3g° "
                "(goal %.3g°) from %d views: about %d more views of the board would bring %s "
                "within its goal",
                q.sigma_center_mm, o.max_sigma_center_mm, q.sigma_rotation_deg,
                o.max_sigma_rotation_deg, q.views, need - q.views,
                centre >= orientation ? "the centre" : "the orientation");
  return buf;
}

}  // namespace

CalibrationResult calibrateRig(const CalibrationObservations& obs, const CalibrationOptions& o) {
  const CharucoBoard board(obs.board);
  const int nc = static_cast<int>(obs.cameras.size());
  const int nf = static_cast<int>(obs.detections.size());
  if (nc == 0) throw std::invalid_argument("calibration: no cameras");
  if (nf == 0) throw std::invalid_argument("calibration: no frame sets");
  if (obs.table_frame_set < 0 || obs.table_frame_set >= nf)
    throw std::invalid_argument("table frame set: " + std::to_string(obs.table_frame_set) +
                                " is not among the " + std::to_string(nf) + " frame sets");
  for (const auto& fs : obs.detections)
    if (static_cast<int>(fs.size()) != nc)
      throw std::invalid_argument("calibration: a frame set has detections for " +
                                  std::to_string(fs.size()) + " cameras, expected " +
                                  std::to_string(nc));
  auto progress = [&](const std::string& stage, int done, int total) {
    if (o.progress) o.progress(stage, done, total);
  };

  CalibrationResult res;
  res.cameras.resize(static_cast<size_t>(nc));
  std::vector<std::vector<View>> views(static_cast<size_t>(nc));
  for (int c = 0; c < nc; ++c) {
    auto& q = res.cameras[static_cast<size_t>(c)];
    q.name = obs.cameras[static_cast<size_t>(c)].name;
    for (int k = 0; k < nf; ++k) {
      const auto& d = obs.detections[static_cast<size_t>(k)][static_cast<size_t>(c)];
      if (static_cast<int>(d.ids.size()) >= o.min_corners && spansTheBoard(board, d))
        views[static_cast<size_t>(c)].push_back({c, k, &d, {}, {}});
    }
    q.views = static_cast<int>(views[static_cast<size_t>(c)].size());
  }

  // 1. Intrinsics of each camera on its own (OpenCV's planar calibration), which also gives
  // each view's board pose in that camera.
  std::vector<Intrinsics> intr(static_cast<size_t>(nc));
  progress("intrinsics", 0, nc);
  tbb::parallel_for(0, nc, [&](int c) {
    auto& q = res.cameras[static_cast<size_t>(c)];
    auto& vs = views[static_cast<size_t>(c)];
    const auto& slot = obs.cameras[static_cast<size_t>(c)];
    if (q.views < o.min_views) {
      q.problem = "too few views: " + std::to_string(q.views) + " frame sets with at least " +
                  std::to_string(o.min_corners) + " corners, " + std::to_string(o.min_views) +
                  " needed";
    } else {
      std::vector<std::vector<cv::Point3f>> object(vs.size());
      std::vector<std::vector<cv::Point2f>> image(vs.size());
      for (size_t v = 0; v < vs.size(); ++v)
        for (size_t i = 0; i < vs[v].detection->ids.size(); ++i) {
          const Eigen::Vector3d& X = board.corner(vs[v].detection->ids[i]);
          object[v].emplace_back(static_cast<float>(X.x()), static_cast<float>(X.y()), 0.f);
          const Eigen::Vector2d& p = vs[v].detection->pixels[i];
          image[v].emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
        }
      cv::Mat K, dist;
      std::vector<cv::Mat> rvecs, tvecs;
      try {
        cv::calibrateCamera(object, image, cv::Size(slot.width, slot.height), K, dist, rvecs, tvecs,
                            o.fix_k3 ? cv::CALIB_FIX_K3 : 0);
        intr[static_cast<size_t>(c)] = fromCv(K, dist);
        for (size_t v = 0; v < vs.size(); ++v)
          vs[v].camera_from_board = fromRvec(rvecs[v], tvecs[v]);
        // Corners of a board seen at a grazing angle are localised worst (and with a bias along
        // the compressed side): such views are left out of the adjustment.
        std::vector<View> kept;
        for (auto& v : vs) {
          const Eigen::Vector3d centre =
              v.camera_from_board *
              Eigen::Vector3d(0.5 * obs.board.widthMm(), 0.5 * obs.board.heightMm(), 0);
          const Eigen::Vector3d normal = v.camera_from_board.linear().col(2);
          const double incidence =
              std::acos(std::clamp(normal.dot(centre.normalized()), -1.0, 1.0)) * kRadToDeg;
          if (incidence <= o.max_incidence_deg)
            kept.push_back(v);
          else
            ++q.steep_views;
        }
        vs = kept;
        q.views = static_cast<int>(vs.size());
        if (q.views < o.min_views)
          q.problem = "too few views: " + std::to_string(q.views) + " frame sets with at least " +
                      std::to_string(o.min_corners) + " corners seen within " +
                      std::to_string(static_cast<int>(o.max_incidence_deg)) + "° of face on (" +
                      std::to_string(q.steep_views) + " more at steeper angles), " +
                      std::to_string(o.min_views) + " needed";
        else
          q.calibrated = true;
      } catch (const cv::Exception& e) {
        q.problem = std::string("intrinsics failed: ") + e.what();
      }
    }
  });
  progress("intrinsics", nc, nc);

  // 2. Chain the cameras and boards to the table board: each step places the camera (or
  // board) reached through the view with the most corners.
  std::vector<bool> camera_known(static_cast<size_t>(nc), false),
      board_known(static_cast<size_t>(nf), false);
  std::vector<Eigen::Isometry3d> camera_from_world(static_cast<size_t>(nc)),
      world_from_board(static_cast<size_t>(nf), Eigen::Isometry3d::Identity());
  {
    Eigen::Isometry3d table = Eigen::Isometry3d::Identity();
    table.linear() = tableUp();
    table.translation() = obs.table_origin_mm;
    world_from_board[static_cast<size_t>(obs.table_frame_set)] = table;
    board_known[static_cast<size_t>(obs.table_frame_set)] = true;
  }
  for (bool grew = true; grew;) {
    grew = false;
    const View* best = nullptr;
    for (int c = 0; c < nc; ++c) {
      if (camera_known[static_cast<size_t>(c)] || !res.cameras[static_cast<size_t>(c)].calibrated)
        continue;
      for (const auto& v : views[static_cast<size_t>(c)])
        if (board_known[static_cast<size_t>(v.frame_set)] &&
            (!best || v.detection->ids.size() > best->detection->ids.size()))
          best = &v;
    }
    if (best) {
      camera_from_world[static_cast<size_t>(best->camera)] =
          best->camera_from_board *
          world_from_board[static_cast<size_t>(best->frame_set)].inverse();
      camera_known[static_cast<size_t>(best->camera)] = true;
      grew = true;
    }
    for (int k = 0; k < nf; ++k) {
      if (board_known[static_cast<size_t>(k)]) continue;
      const View* by = nullptr;
      for (int c = 0; c < nc; ++c) {
        if (!camera_known[static_cast<size_t>(c)]) continue;
        for (const auto& v : views[static_cast<size_t>(c)])
          if (v.frame_set == k && (!by || v.detection->ids.size() > by->detection->ids.size()))
            by = &v;
      }
      if (by) {
        world_from_board[static_cast<size_t>(k)] =
            camera_from_world[static_cast<size_t>(by->camera)].inverse() * by->camera_from_board;
        board_known[static_cast<size_t>(k)] = true;
        grew = true;
      }
    }
  }
  if (std::none_of(res.cameras.begin(), res.cameras.end(),
                   [](const CameraQuality& q) { return q.calibrated; })) {
    std::string why;
    for (const auto& q : res.cameras)
      why += "\n  " + q.name + ": " + q.problem;
    throw std::invalid_argument("no camera could be calibrated:" + why);
  }
  if (std::none_of(camera_known.begin(), camera_known.end(), [](bool b) { return b; }))
    throw std::invalid_argument(
        "table frame set " + std::to_string(obs.table_frame_set) +
        ": no camera with usable intrinsics sees the board lying on the table, so the rig "
        "cannot be placed in the world frame");
  for (int c = 0; c < nc; ++c) {
    auto& q = res.cameras[static_cast<size_t>(c)];
    if (q.calibrated && !camera_known[static_cast<size_t>(c)]) {
      q.calibrated = false;
      q.problem = "no view of a board that a placed camera also saw: cannot be placed in the rig";
    }
  }

  // 3. Bundle adjustment of every camera and board pose together.
  std::vector<Pose> cam_pose(static_cast<size_t>(nc)), board_pose(static_cast<size_t>(nf));
  for (int c = 0; c < nc; ++c)
    cam_pose[static_cast<size_t>(c)] = Pose::from(camera_from_world[static_cast<size_t>(c)]);
  for (int k = 0; k < nf; ++k)
    board_pose[static_cast<size_t>(k)] = Pose::from(world_from_board[static_cast<size_t>(k)]);
  for (int c = 0; c < nc; ++c)
    for (auto& v : views[static_cast<size_t>(c)])
      v.inlier.assign(v.detection->ids.size(), true);

  auto build = [&](ceres::Problem& problem, bool robust) {
    int n = 0;
    for (int c = 0; c < nc; ++c) {
      if (!res.cameras[static_cast<size_t>(c)].calibrated) continue;
      for (auto& v : views[static_cast<size_t>(c)]) {
        if (!board_known[static_cast<size_t>(v.frame_set)]) continue;
        auto& cp = cam_pose[static_cast<size_t>(c)];
        auto& bp = board_pose[static_cast<size_t>(v.frame_set)];
        for (size_t i = 0; i < v.detection->ids.size(); ++i) {
          if (!v.inlier[i]) continue;
          auto* cost = new ceres::AutoDiffCostFunction<CornerResidual, 2, 9, 4, 3, 4, 3>(
              new CornerResidual{board.corner(v.detection->ids[i]), v.detection->pixels[i]});
          problem.AddResidualBlock(cost, robust ? new ceres::HuberLoss(1.0) : nullptr,
                                   intr[static_cast<size_t>(c)].data(), cp.q.data(), cp.t.data(),
                                   bp.q.data(), bp.t.data());
          ++n;
        }
      }
    }
    for (int c = 0; c < nc; ++c) {
      if (!res.cameras[static_cast<size_t>(c)].calibrated) continue;
      problem.SetManifold(cam_pose[static_cast<size_t>(c)].q.data(), new ceres::QuaternionManifold);
      if (o.fix_k3)
        problem.SetManifold(intr[static_cast<size_t>(c)].data(), new ceres::SubsetManifold(9, {8}));
    }
    for (int k = 0; k < nf; ++k) {
      auto& bp = board_pose[static_cast<size_t>(k)];
      if (!problem.HasParameterBlock(bp.q.data())) continue;
      problem.SetManifold(bp.q.data(), new ceres::QuaternionManifold);
      if (k == obs.table_frame_set) {
        problem.SetParameterBlockConstant(bp.q.data());
        problem.SetParameterBlockConstant(bp.t.data());
      }
    }
    return n;
  };
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = 200;
  so.num_threads =
      o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency());
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  auto residual = [&](int c, const View& v, size_t i) {
    double r[2];
    const auto& cp = cam_pose[static_cast<size_t>(c)];
    const auto& bp = board_pose[static_cast<size_t>(v.frame_set)];
    CornerResidual{board.corner(v.detection->ids[i]), v.detection->pixels[i]}(
        intr[static_cast<size_t>(c)].data(), cp.q.data(), cp.t.data(), bp.q.data(), bp.t.data(), r);
    return std::hypot(r[0], r[1]);
  };
  {
    progress("adjust", 0, 2);
    ceres::Problem problem;
    build(problem, true);
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    res.iterations += static_cast<int>(summary.iterations.size());
    for (int c = 0; c < nc; ++c) {
      if (!res.cameras[static_cast<size_t>(c)].calibrated) continue;
      for (auto& v : views[static_cast<size_t>(c)]) {
        if (!board_known[static_cast<size_t>(v.frame_set)]) continue;
        for (size_t i = 0; i < v.inlier.size(); ++i)
          if (residual(c, v, i) > o.outlier_px) {
            v.inlier[i] = false;
            ++res.cameras[static_cast<size_t>(c)].dropped;
            ++res.dropped;
          }
      }
    }
  }
  progress("adjust", 1, 2);
  ceres::Problem problem;
  res.observations = build(problem, false);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  res.iterations += static_cast<int>(summary.iterations.size());
  if (!summary.IsSolutionUsable())
    throw std::runtime_error("bundle adjustment failed: " + summary.message);
  progress("adjust", 2, 2);

  // 4. Figures per camera.
  double sum2 = 0;
  for (int c = 0; c < nc; ++c) {
    auto& q = res.cameras[static_cast<size_t>(c)];
    q.coverage_map = cv::Mat::zeros(kGridY, kGridX, CV_32S);
    if (!q.calibrated) continue;
    const auto& slot = obs.cameras[static_cast<size_t>(c)];
    double s2 = 0;
    for (const auto& v : views[static_cast<size_t>(c)]) {
      if (!board_known[static_cast<size_t>(v.frame_set)]) continue;
      for (size_t i = 0; i < v.inlier.size(); ++i) {
        if (!v.inlier[i]) continue;
        const double e = residual(c, v, i);
        s2 += e * e;
        ++q.corners;
        const Eigen::Vector2d& p = v.detection->pixels[i];
        const int gx = std::clamp(static_cast<int>(p.x() * kGridX / slot.width), 0, kGridX - 1);
        const int gy = std::clamp(static_cast<int>(p.y() * kGridY / slot.height), 0, kGridY - 1);
        ++q.coverage_map.at<int>(gy, gx);
      }
    }
    sum2 += s2;
    q.rms_px = q.corners ? std::sqrt(s2 / q.corners) : 0;
    q.coverage = cv::countNonZero(q.coverage_map) / double(kGridX * kGridY);
  }
  res.rms_px = res.observations ? std::sqrt(sum2 / res.observations) : 0;

  // 5. Standard deviations of each camera's pose, scaled by the residuals' variance.
  if (o.uncertainty) {
    progress("uncertainty", 0, 1);
    ceres::Covariance::Options co;
    co.num_threads = so.num_threads;
    co.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (int c = 0; c < nc; ++c) {
      if (!res.cameras[static_cast<size_t>(c)].calibrated) continue;
      const auto& cp = cam_pose[static_cast<size_t>(c)];
      blocks.emplace_back(cp.q.data(), cp.q.data());
      blocks.emplace_back(cp.q.data(), cp.t.data());
      blocks.emplace_back(cp.t.data(), cp.t.data());
    }
    // Degrees of freedom: residuals less the free parameters (tangent sizes).
    std::vector<double*> blocks_all;
    problem.GetParameterBlocks(&blocks_all);
    int params = 0;
    for (double* b : blocks_all)
      if (!problem.IsParameterBlockConstant(b)) params += problem.ParameterBlockTangentSize(b);
    const double dof = std::max(1, 2 * res.observations - params);
    const double variance = 2 * res.observations * res.rms_px * res.rms_px / (2 * dof);
    if (cov.Compute(blocks, &problem)) {
      for (int c = 0; c < nc; ++c) {
        auto& q = res.cameras[static_cast<size_t>(c)];
        if (!q.calibrated) continue;
        const auto& cp = cam_pose[static_cast<size_t>(c)];
        Eigen::Matrix3d Sqq, Sqt, Stt;
        Eigen::Matrix<double, 3, 3, Eigen::RowMajor> buf;
        cov.GetCovarianceBlockInTangentSpace(cp.q.data(), cp.q.data(), buf.data());
        Sqq = buf;
        cov.GetCovarianceBlockInTangentSpace(cp.q.data(), cp.t.data(), buf.data());
        Sqt = buf;
        cov.GetCovarianceBlockInTangentSpace(cp.t.data(), cp.t.data(), buf.data());
        Stt = buf;
        detail::poseSigmas(cp.iso(), Sqq, Sqt, Stt, variance, &q.sigma_center_mm,
                           &q.sigma_rotation_deg);
      }
    } else {
      res.warnings.push_back(
          "the extrinsics' uncertainty could not be computed (rank-deficient "
          "problem); the standard deviations are not reported");
    }
    progress("uncertainty", 1, 1);
  }

  // 6. The calibrated rig, flags and warnings.
  for (int c = 0; c < nc; ++c) {
    auto& q = res.cameras[static_cast<size_t>(c)];
    const auto& slot = obs.cameras[static_cast<size_t>(c)];
    if (!q.calibrated) {
      res.warnings.push_back(q.name + ": not calibrated: " + q.problem);
      continue;
    }
    CameraCalibration cam;
    cam.name = slot.name;
    cam.role = slot.role;
    cam.width = slot.width;
    cam.height = slot.height;
    const auto& in = intr[static_cast<size_t>(c)];
    cam.K << in[0], 0, in[2], 0, in[1], in[3], 0, 0, 1;
    cam.dist << in[4], in[5], in[6], in[7], in[8];
    const Eigen::Isometry3d T = cam_pose[static_cast<size_t>(c)].iso();
    cam.R = T.linear();
    cam.t = T.translation();
    res.rig.cameras.push_back(cam);
    if (q.rms_px > o.max_rms_px) {
      q.problem = "reprojection RMS " + std::to_string(q.rms_px) + " px is above " +
                  std::to_string(o.max_rms_px) + " px";
      res.warnings.push_back(q.name + ": " + q.problem);
    } else if (q.coverage < 0.5) {
      q.problem = "corners cover only " + std::to_string(static_cast<int>(100 * q.coverage)) +
                  "% of the image; the distortion is extrapolated elsewhere";
      res.warnings.push_back(q.name + ": " + q.problem);
    } else if (const std::string s = sigmaProblem(q, o); !s.empty()) {
      q.problem = s;
      res.warnings.push_back(q.name + ": " + q.problem);
    }
  }
  for (int k = 0; k < nf; ++k)
    if (board_known[static_cast<size_t>(k)]) {
      res.frame_sets_used.push_back(k);
      res.world_from_board[k] = board_pose[static_cast<size_t>(k)].iso();
    }
  return res;
}

}  // namespace handscan::calib
