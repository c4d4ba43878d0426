#include "core/calibration.h"

#include <cctype>
#include <cmath>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <sstream>

#include "core/enum_names.h"
#include "core/lens.h"
#include "core/printable.h"

namespace handscan {

constexpr EnumName<CameraRole> kCameraRoleNames[] = {{CameraRole::kScanner, "scanner"},
                                                     {CameraRole::kMarker, "marker"}};

const char* toString(CameraRole role) {
  return nameIn(kCameraRoleNames, role);
}

bool parseCameraRole(const std::string& name, CameraRole* role) {
  return parseByName(name, kCameraRoleNames, role);
}

Eigen::Vector2d PinholeModel::distort(const Eigen::Vector2d& p) const {
  Eigen::Vector2d d;
  LensDistortion<double>::from(dist).apply(p.x(), p.y(), &d.x(), &d.y());
  return d;
}

Eigen::Vector2d PinholeModel::undistort(const Eigen::Vector2d& d) const {
  const auto lens = LensDistortion<double>::from(dist);
  Eigen::Vector2d p = d;
  for (int i = 0; i < 30; ++i) {
    const double x = p.x(), y = p.y();
    const double r2 = x * x + y * y;
    const double radial = lens.radial(r2);
    double dx, dy;
    lens.tangential(x, y, r2, &dx, &dy);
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
    // FileNode::operator[] asserts (cv::Exception) on anything but a map.
    if (!parent.isMap()) fail(field, "missing field (where it belongs is not a map)");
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
    // cv::read allocates rows × cols before it looks at the data: a typo of a size asks for
    // gigabytes. The declared shape is checked first.
    const auto wrongShape = [&](int r, int c) {
      std::ostringstream s;
      s << "wrong shape " << r << "x" << c << ", expected " << rows << "x" << cols;
      fail(field, s.str());
    };
    if (!n.isMap() || !n["rows"].isInt() || !n["cols"].isInt()) fail(field, "not an opencv-matrix");
    const int declared_rows = static_cast<int>(n["rows"]),
              declared_cols = static_cast<int>(n["cols"]);
    if (!(declared_rows == rows && declared_cols == cols) &&
        !(allowTransposed && declared_rows == cols && declared_cols == rows))
      wrongShape(declared_rows, declared_cols);
    cv::Mat m;
    try {
      n >> m;
    } catch (const cv::Exception&) {
      fail(field, "not an opencv-matrix");
    }
    if (m.empty()) fail(field, "not an opencv-matrix");
    // A matrix of several channels has the shape but not the values (cv2eigen asserts on it).
    if (m.channels() != 1)
      fail(field, "expected one value per element (got dt with " + std::to_string(m.channels()) +
                      " channels)");
    const bool ok =
        (m.rows == rows && m.cols == cols) || (allowTransposed && m.rows == cols && m.cols == rows);
    if (!ok) wrongShape(m.rows, m.cols);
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

// OpenCV 4.6's YAML parser loops forever when text follows a first collection that ended
// early (a line indented less than its first key, a "..." line, a flow collection at the top, a
// top-level "-" after the map): after such a collection it skips three characters and waits,
// without advancing, for a "---" at a lone '-'. The layout saveRig writes, one block map with
// each top-level key at the start of a line of its own ("key:" or "key: value"), no control
// characters, is checked before OpenCV parses the file.
void checkLayout(const std::string& file) {
  std::ifstream f(file, std::ios::binary);
  if (!f) throw CalibrationError(file + ": cannot open rig calibration");
  std::string line;
  bool content = false;
  auto refuse = [&](int n, const std::string& what) {
    throw CalibrationError(file + ": line " + std::to_string(n) + ": " + what + " (got '" +
                           printable(line.substr(0, 20), 20) + "')");
  };
  for (int n = 1; std::getline(f, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();  // a file saved on Windows
    for (const char ch : line)
      if (static_cast<unsigned char>(ch) < 0x20 && ch != '\t') refuse(n, "a control character");
    const size_t first = line.find_first_not_of(' ');
    if (first == std::string::npos || line[first] == '#') continue;
    const bool marker = line.rfind("---", 0) == 0 || line.rfind("...", 0) == 0;
    if (marker && (content || line.find_first_not_of(' ', 3) != std::string::npos))
      refuse(n, "expected one YAML document, its keys on lines of their own");
    if (marker || first > 0 || (!content && line[0] == '%')) continue;
    // A line at the start: a top-level key, "name:" or "name: value".
    size_t k = 0;
    while (k < line.size() && (std::isalnum(static_cast<unsigned char>(line[k])) || line[k] == '_'))
      ++k;
    if (k == 0 || k >= line.size() || line[k] != ':' || (k + 1 < line.size() && line[k + 1] != ' '))
      refuse(n, "expected a top-level key at the start of the line");
    content = true;
  }
}

}  // namespace

RigCalibration loadRig(const std::filesystem::path& path) {
  const std::string file = path.string();
  RigReader reader(file);
  checkLayout(file);
  cv::FileStorage fs;
  try {
    if (!fs.open(file, cv::FileStorage::READ | cv::FileStorage::FORMAT_YAML))
      throw CalibrationError(file + ": cannot open rig calibration");
  } catch (const cv::Exception& e) {
    throw CalibrationError(file + ": not a readable cv::FileStorage YAML file (" + e.err + ")");
  } catch (const std::exception& e) {
    // OpenCV's YAML parser lets its own slips out too (a std::length_error for a key of colons).
    throw CalibrationError(file + ": not a readable cv::FileStorage YAML file (" + e.what() + ")");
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
    if (!parseCameraRole(role, &cam.role))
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
