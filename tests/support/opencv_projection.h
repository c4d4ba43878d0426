// World points projected by OpenCV's own cv::projectPoints with a camera of rig.yaml: the
// independent reference the calibration tests judge the simulator and the solver against.
#pragma once

#include <Eigen/Core>
#include <opencv2/calib3d.hpp>
#include <vector>

#include "core/calibration.h"

namespace handscan::testing {

inline std::vector<cv::Point2f> projectWithOpenCv(const PinholeModel& cam,
                                                  const std::vector<Eigen::Vector3d>& world) {
  std::vector<cv::Point3f> points;
  for (const auto& p : world)
    points.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()),
                        static_cast<float>(p.z()));
  cv::Mat K(3, 3, CV_64F), dist(1, 5, CV_64F), R(3, 3, CV_64F), rvec, tvec(3, 1, CV_64F);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      K.at<double>(i, j) = cam.K(i, j);
      R.at<double>(i, j) = cam.R(i, j);
    }
    tvec.at<double>(i) = cam.t(i);
  }
  for (int i = 0; i < 5; ++i)
    dist.at<double>(i) = cam.dist[i];
  cv::Rodrigues(R, rvec);
  std::vector<cv::Point2f> px;
  cv::projectPoints(points, rvec, tvec, K, dist, px);
  return px;
}

}  // namespace handscan::testing
