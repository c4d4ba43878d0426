#include "evaluation/model_fit.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "simulator/clip.h"

namespace handscan::sim {

namespace {

CameraCalibration fitCamera(const CameraCalibration& truth, const LensModel& lens,
                            const ModelFitOptions& o) {
  std::vector<cv::Point3f> object;
  std::vector<cv::Point2f> image;
  for (int k = 0; k < o.depths; ++k) {
    const double z = o.depths == 1 ? (o.near_mm + o.far_mm) / 2
                                   : o.near_mm + (o.far_mm - o.near_mm) * k / (o.depths - 1);
    for (int j = 0; j < o.rows; ++j)
      for (int i = 0; i < o.columns; ++i) {
        const double u = o.margin_px + (truth.width - 1 - 2 * o.margin_px) * i / (o.columns - 1),
                     v = o.margin_px + (truth.height - 1 - 2 * o.margin_px) * j / (o.rows - 1);
        // The ray that reaches pixel (u, v) through the true lens: the five-coefficient
        // model's ray of the pixel the prism moves there (the renderer's thinPrismSource).
        const Eigen::Vector2d s = thinPrismSource(lens, truth, u, v);
        const Eigen::Vector2d n = truth.normalised(s.x(), s.y());
        const Eigen::Vector3d world =
            truth.R.transpose() * (Eigen::Vector3d(n.x(), n.y(), 1) * z - truth.t);
        object.emplace_back(static_cast<float>(world.x()), static_cast<float>(world.y()),
                            static_cast<float>(world.z()));
        image.emplace_back(static_cast<float>(u), static_cast<float>(v));
      }
  }
  cv::Mat K, dist(1, 5, CV_64F);
  cv::eigen2cv(truth.K, K);
  for (int i = 0; i < 5; ++i)
    dist.at<double>(0, i) = truth.dist(i);
  std::vector<cv::Mat> rvecs, tvecs;
  const int flags = cv::CALIB_USE_INTRINSIC_GUESS | (o.fix_k3 ? cv::CALIB_FIX_K3 : 0);
  cv::calibrateCamera(
      std::vector<std::vector<cv::Point3f>>{object}, std::vector<std::vector<cv::Point2f>>{image},
      cv::Size(truth.width, truth.height), K, dist, rvecs, tvecs, flags,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  CameraCalibration fit = truth;
  cv::cv2eigen(K, fit.K);
  for (int i = 0; i < 5; ++i)
    fit.dist(i) = dist.at<double>(0, i);
  cv::Mat R;
  cv::Rodrigues(rvecs[0], R);
  cv::cv2eigen(R, fit.R);
  for (int i = 0; i < 3; ++i)
    fit.t(i) = tvecs[0].at<double>(i);
  return fit;
}

}  // namespace

RigCalibration fitFiveCoefficientModel(const RigCalibration& truth, const LensModel& lens,
                                       uint64_t seed, const ModelFitOptions& options) {
  RigCalibration fit = truth;
  for (size_t c = 0; c < truth.cameras.size(); ++c) {
    LensModel l = lens;
    l.thin_prism_angle = thinPrismAngle(seed, c);  // as the clip rendered camera c
    fit.cameras[c] = fitCamera(truth.cameras[c], l, options);
  }
  return fit;
}

std::optional<ClipPrism> readClipPrism(const std::filesystem::path& clip) {
  const auto yaml = clip / "clip.yaml";
  YAML::Node y;
  try {
    y = YAML::LoadFile(yaml.string());
  } catch (const YAML::Exception& e) {
    throw std::invalid_argument(yaml.string() + ": " + e.what());
  }
  // A field as T, or an error naming it and what it holds.
  auto field = [&yaml]<typename T>(const YAML::Node& node, const char* name, T*) {
    try {
      return node.as<T>();
    } catch (const YAML::Exception&) {
      std::string got = "nothing";
      if (node.IsDefined()) {
        YAML::Emitter e;
        e << node;
        got = std::string("'") + e.c_str() + "'";
      }
      throw std::invalid_argument(yaml.string() + ": " + name + ": expected " +
                                  (std::is_same_v<T, double> ? "a number" : "a whole number ≥ 0") +
                                  " (got " + got + ")");
    }
  };
  const YAML::Node models = y.IsMap() ? y["models"] : YAML::Node();
  const YAML::Node lens_node = models.IsMap() ? models["lens"] : YAML::Node();
  if (!lens_node.IsMap() || !lens_node["thin_prism"]) return std::nullopt;
  ClipPrism prism;
  double& s = prism.lens.thin_prism;
  s = field(lens_node["thin_prism"], "models.lens.thin_prism", static_cast<double*>(nullptr));
  if (s == 0) return std::nullopt;
  if (!std::isfinite(s) || std::abs(s) > 0.1) {
    char got[32];
    std::snprintf(got, sizeof got, "%g", s);
    throw std::invalid_argument(yaml.string() + ": models.lens.thin_prism: " + got +
                                " is no lens's (|s| ≤ 0.1)");
  }
  prism.seed = field(y["seed"], "seed", static_cast<uint64_t*>(nullptr));
  return prism;
}

std::optional<RigCalibration> fitFiveCoefficientModel(const std::filesystem::path& clip,
                                                      const ModelFitOptions& options) {
  const auto prism = readClipPrism(clip);
  if (!prism) return std::nullopt;
  return fitFiveCoefficientModel(loadRig(clip / "truth" / "rig.yaml"), prism->lens, prism->seed,
                                 options);
}

}  // namespace handscan::sim
