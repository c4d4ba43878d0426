// Camera and projector calibration: the OpenCV pinhole model with 5-parameter distortion,
// world → camera as x_c = R x_w + t (millimetres), image x right, y down, z forward.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace cv {
class FileStorage;
}  // namespace cv

namespace handscan {

using Vector5d = Eigen::Matrix<double, 5, 1>;

// Thrown for any bad calibration input; what() names the file, the field and the value.
class CalibrationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class CameraRole { kScanner, kMarker };
const char* toString(CameraRole role);
// Sets *role to the role named `name` ("scanner", "marker"); false when it names none.
bool parseCameraRole(const std::string& name, CameraRole* role);

// One pinhole device (camera or projector). Plain value type, safe to share read-only.
struct PinholeModel {
  int width = 0;   // pixels
  int height = 0;  // pixels
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Vector5d dist = Vector5d::Zero();  // k1 k2 p1 p2 k3, OpenCV order
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();  // mm

  // Camera centre in world coordinates (mm).
  Eigen::Vector3d center() const { return -R.transpose() * t; }
  Eigen::Vector3d toCamera(const Eigen::Vector3d& world) const { return R * world + t; }

  // Applies the distortion to normalised coordinates (x/z, y/z).
  Eigen::Vector2d distort(const Eigen::Vector2d& normalised) const;
  // Inverts distort() by fixed-point iteration; accurate to ~1e-12 for lens-like distortion.
  Eigen::Vector2d undistort(const Eigen::Vector2d& distorted) const;

  // Projects a world point to pixel coordinates (pixel centres at integers, OpenCV style).
  // Returns nothing for points behind the camera.
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& world) const;
  // The same for a point in this camera's frame.
  std::optional<Eigen::Vector2d> projectCamera(const Eigen::Vector3d& camera_point) const;
  // Undistorted normalised coordinates (x/z, y/z) of the ray through pixel (u, v).
  Eigen::Vector2d normalised(double u, double v) const;
  // Unit direction, in world coordinates, of the ray through pixel (u, v).
  Eigen::Vector3d pixelRay(double u, double v) const;
};

struct CameraCalibration : PinholeModel {
  std::string name;
  CameraRole role = CameraRole::kMarker;
};

struct RigCalibration {
  std::vector<CameraCalibration> cameras;
  PinholeModel projector;

  int cameraIndex(const std::string& name) const;  // -1 when absent
};

// Reads rig.yaml (cv::FileStorage YAML). Throws CalibrationError naming the field on any
// missing field, wrong matrix shape, non-positive size, bad intrinsics or non-rotation R.
RigCalibration loadRig(const std::filesystem::path& path);
// `extra` may append top-level entries after the projector (the calibration's record); loadRig
// ignores entries it does not know.
void saveRig(const RigCalibration& rig, const std::filesystem::path& path,
             const std::function<void(cv::FileStorage&)>& extra = {});

}  // namespace handscan
