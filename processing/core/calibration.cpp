#include "processing/core/calibration.h"

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <sstream>

namespace handscan {

const char* toString(CameraRole role) {
  return role == CameraRole::kScanner ? "scanner" : "marker";
}

Eigen::Vector2d PinholeModel::distort(const Eigen::Vector2d& p) const {
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3], k3 = dist[4];
  const double x = p.x(), y = p.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
          y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d PinholeModel::undistort(const Eigen::Vector2d& d) const {
  const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3], k3 = dist[4];
  Eigen::Vector2d p = d;
  for (int i = 0; i < 30; ++i) {
    const double x = p.x(), y = p.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    const double dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    const Eigen::Vector2d next((d.x() - dx) / radial, (d.y() - dy) / radial);
    if ((next - p).squaredNorm() < 1e-26) return next;
    p = next;
  }
  return p;
}

std::optional<Eigen::Vector2d> PinholeModel::project(const Eigen::Vector3d& world) const {
  return projectCamera(toCamera(world));
}

std::optional<Eigen::Vector2d> PinholeModel::projectCamera(const Eigen::Vector3d& c) const {
  if (c.z() <= 1e-9) return std::nullopt;
  const Eigen::Vector2d d = distort(c.head<2>() / c.z());
  return Eigen::Vector2d(K(0, 0) * d.x() + K(0, 1) * d.y() + K(0, 2), K(1, 1) * d.y() + K(1, 2));
}

Eigen::Vector2d PinholeModel::normalised(double u, double v) const {
  const double yd = (v - K(1, 2)) / K(1, 1);
  const double xd = (u - K(0, 2) - K(0, 1) * yd) / K(0, 0);
  return undistort({xd, yd});
}

Eigen::Vector3d PinholeModel::pixelRay(double u, double v) const {
  const Eigen::Vector2d n = normalised(u, v);
  return (R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
}

int RigCalibration::cameraIndex(const std::string& name) const {
  for (size_t i = 0; i < cameras.size(); ++i)
    if (cameras[i].name == name) return static_cast<int>(i);
  return -1;
}

namespace {

class RigReader {
 public:
  explicit RigReader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw CalibrationError(file_ + ": " + field + ": " + what);
  }

  cv::FileNode require(const cv::FileNode& parent, const std::string& key,
                       const std::string& field) const {
    cv::FileNode n = parent[key];
    if (n.empty() || n.isNone()) fail(field, "missing field");
    return n;
  }

  int positiveInt(const cv::FileNode& parent, const std::string& key,
                  const std::string& prefix) const {
    const std::string field = prefix + key;
    cv::FileNode n = require(parent, key, field);
    if (!n.isInt()) fail(field, "expected an integer");
    const int v = static_cast<int>(n);
    if (v <= 0) fail(field, "must be positive, got " + std::to_string(v));
    // No camera is wider: a typo of 64000 would have tools allocate gigabytes per image.
    if (v > 16384) fail(field, "must be at most 16384, got " + std::to_string(v));
    return v;
  }

  cv::Mat matrix(const cv::FileNode& parent, const std::string& key, const std::string& field,
                 int rows, int cols, bool allowTransposed = false) const {
    cv::FileNode n = require(parent, key, field);
    cv::Mat m;
    try {
      n >> m;
    } catch (const cv::Exception&) {
      fail(field, "not an opencv-matrix");
    }
    if (m.empty()) fail(field, "not an opencv-matrix");
    const bool ok =
        (m.rows == rows && m.cols == cols) || (allowTransposed && m.rows == cols && m.cols == rows);
    if (!ok) {
      std::ostringstream s;
      s << "wrong shape " << m.rows << "x" << m.cols << ", expected " << rows << "x" << cols;
      fail(field, s.str());
    }
    m.convertTo(m, CV_64F);
    for (int i = 0; i < m.rows; ++i)
      for (int j = 0; j < m.cols; ++j)
        if (!std::isfinite(m.at<double>(i, j))) fail(field, "contains a non-finite value");
    return allowTransposed && m.rows != rows ? m.t() : m;
  }

  PinholeModel pinhole(const cv::FileNode& node, const std::string& prefix) const {
    PinholeModel p;
    p.width = positiveInt(node, "width", prefix);
    p.height = positiveInt(node, "height", prefix);
    cv::cv2eigen(matrix(node, "K", prefix + "K", 3, 3), p.K);
    if (p.K(0, 0) <= 0 || p.K(1, 1) <= 0)
      fail(prefix + "K", "focal lengths must be positive, got fx=" + std::to_string(p.K(0, 0)) +
                             " fy=" + std::to_string(p.K(1, 1)));
    if (p.K(1, 0) != 0 || p.K(2, 0) != 0 || p.K(2, 1) != 0 || p.K(2, 2) != 1)
      fail(prefix + "K", "bottom-left must be zero and K[2][2] must be 1");
    cv::Mat d = matrix(node, "dist", prefix + "dist", 1, 5, true);
    for (int i = 0; i < 5; ++i)
      p.dist[i] = d.at<double>(0, i);
    cv::cv2eigen(matrix(node, "R", prefix + "R", 3, 3), p.R);
    const double orth = (p.R.transpose() * p.R - Eigen::Matrix3d::Identity()).norm();
    const double det = p.R.determinant();
    if (orth > 1e-6 || std::abs(det - 1) > 1e-6) {
      std::ostringstream s;
      s << "not a rotation (|R^T R - I| = " << orth << ", det = " << det << ")";
      fail(prefix + "R", s.str());
    }
    cv::Mat t = matrix(node, "t", prefix + "t", 3, 1, true);
    for (int i = 0; i < 3; ++i)
      p.t[i] = t.at<double>(i, 0);
    return p;
  }

 private:
  std::string file_;
};

void writePinhole(cv::FileStorage& fs, const PinholeModel& p) {
  cv::Mat K, R, t, dist;
  cv::eigen2cv(p.K, K);
  cv::eigen2cv(p.R, R);
  cv::eigen2cv(p.t, t);
  Eigen::Matrix<double, 1, 5> d = p.dist.transpose();
  cv::eigen2cv(d, dist);
  fs << "width" << p.width << "height" << p.height << "K" << K << "dist" << dist << "R" << R << "t"
     << t;
}

}  // namespace

RigCalibration loadRig(const std::filesystem::path& path) {
  const std::string file = path.string();
  RigReader reader(file);
  cv::FileStorage fs;
  try {
    if (!fs.open(file, cv::FileStorage::READ | cv::FileStorage::FORMAT_YAML))
      throw CalibrationError(file + ": cannot open rig calibration");
  } catch (const cv::Exception& e) {
    throw CalibrationError(file + ": not a readable cv::FileStorage YAML file (" + e.err + ")");
  }
  RigCalibration rig;
  cv::FileNode cams = reader.require(fs.root(), "cameras", "cameras");
  if (!cams.isSeq() || cams.size() == 0) reader.fail("cameras", "expected a non-empty sequence");
  for (size_t i = 0; i < cams.size(); ++i) {
    const std::string prefix = "cameras[" + std::to_string(i) + "].";
    cv::FileNode node = cams[static_cast<int>(i)];
    CameraCalibration cam;
    cv::FileNode name = reader.require(node, "name", prefix + "name");
    if (!name.isString() || name.string().empty()) reader.fail(prefix + "name", "expected a name");
    cam.name = name.string();
    if (rig.cameraIndex(cam.name) >= 0)
      reader.fail(prefix + "name", "duplicate '" + cam.name + "'");
    const std::string role = reader.require(node, "role", prefix + "role").string();
    if (role == "scanner")
      cam.role = CameraRole::kScanner;
    else if (role == "marker")
      cam.role = CameraRole::kMarker;
    else
      reader.fail(prefix + "role", "expected scanner or marker, got '" + role + "'");
    static_cast<PinholeModel&>(cam) = reader.pinhole(node, prefix);
    rig.cameras.push_back(std::move(cam));
  }
  rig.projector = reader.pinhole(reader.require(fs.root(), "projector", "projector"), "projector.");
  return rig;
}

void saveRig(const RigCalibration& rig, const std::filesystem::path& path,
             const std::function<void(cv::FileStorage&)>& extra) {
  cv::FileStorage fs(path.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
  if (!fs.isOpened()) throw CalibrationError(path.string() + ": cannot write rig calibration");
  fs << "cameras"
     << "[";
  for (const auto& cam : rig.cameras) {
    fs << "{"
       << "name" << cam.name << "role" << toString(cam.role);
    writePinhole(fs, cam);
    fs << "}";
  }
  fs << "]";
  fs << "projector"
     << "{";
  writePinhole(fs, rig.projector);
  fs << "}";
  if (extra) extra(fs);
}

}  // namespace handscan
