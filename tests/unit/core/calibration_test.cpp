#include "core/calibration.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>
#include <sstream>

#include "tests/support/error_of.h"
#include "tests/support/temp_dir.h"

namespace handscan {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

PinholeModel exampleCamera() {
  PinholeModel p;
  p.width = 1600;
  p.height = 1200;
  p.K << 2650, 0, 801.3, 0, 2652, 597.8, 0, 0, 1;
  p.dist << -0.09, 0.06, 2e-4, -1e-4, 0.001;
  p.R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized()).toRotationMatrix();
  p.t = Eigen::Vector3d(12, -30, 510);
  return p;
}

RigCalibration exampleRig() {
  RigCalibration rig;
  for (int i = 0; i < 3; ++i) {
    CameraCalibration c;
    static_cast<PinholeModel&>(c) = exampleCamera();
    c.name = "cam_0" + std::to_string(i);
    c.role = i == 0 ? CameraRole::kScanner : CameraRole::kMarker;
    c.t.x() += i;
    rig.cameras.push_back(c);
  }
  rig.projector = exampleCamera();
  rig.projector.width = 1280;
  rig.projector.height = 800;
  return rig;
}

// Writes rig.yaml with cv::FileStorage directly, letting a test break one field.
using Mutator = std::function<bool(int camera, const std::string& key, cv::FileStorage&)>;
fs::path writeRigWith(const fs::path& path, const Mutator& mutate) {
  const RigCalibration rig = exampleRig();
  cv::FileStorage f(path.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
  auto writeDevice = [&](int cam, const PinholeModel& p) {
    cv::Mat K, R, t;
    cv::eigen2cv(p.K, K);
    cv::eigen2cv(p.R, R);
    cv::eigen2cv(p.t, t);
    Eigen::Matrix<double, 1, 5> d = p.dist.transpose();
    cv::Mat dist;
    cv::eigen2cv(d, dist);
    auto put = [&](const std::string& key, auto value) {
      if (!mutate(cam, key, f)) f << key << value;
    };
    put("width", p.width);
    put("height", p.height);
    put("K", K);
    put("dist", dist);
    put("R", R);
    put("t", t);
  };
  f << "cameras"
    << "[";
  for (int i = 0; i < 3; ++i) {
    f << "{";
    if (!mutate(i, "name", f)) f << "name" << rig.cameras[i].name;
    if (!mutate(i, "role", f)) f << "role" << toString(rig.cameras[i].role);
    writeDevice(i, rig.cameras[i]);
    f << "}";
  }
  f << "]"
    << "projector"
    << "{";
  writeDevice(-1, rig.projector);
  f << "}";
  return path;
}

std::string loadError(const fs::path& path) {
  return testing::errorOf<CalibrationError>(path, [](const fs::path& p) { loadRig(p); });
}

TEST(Calibration, RoundTripKeepsEveryField) {
  const RigCalibration rig = exampleRig();
  const testing::TempDir tmp("handscan_test");
  const fs::path path = tmp / "rig.yaml";
  saveRig(rig, path);
  const RigCalibration back = loadRig(path);
  fs::remove(path);
  ASSERT_EQ(back.cameras.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back.cameras[i].name, rig.cameras[i].name);
    EXPECT_EQ(back.cameras[i].role, rig.cameras[i].role);
    EXPECT_EQ(back.cameras[i].width, 1600);
    EXPECT_LT((back.cameras[i].K - rig.cameras[i].K).norm(), 1e-9);
    EXPECT_LT((back.cameras[i].dist - rig.cameras[i].dist).norm(), 1e-12);
    EXPECT_LT((back.cameras[i].R - rig.cameras[i].R).norm(), 1e-12);
    EXPECT_LT((back.cameras[i].t - rig.cameras[i].t).norm(), 1e-9);
  }
  EXPECT_EQ(back.projector.width, 1280);
}

TEST(Calibration, RejectsMissingField) {
  const testing::TempDir tmp("handscan_test");
  const auto path = writeRigWith(tmp / "missing.yaml", [](int cam, const std::string& key, auto&) {
    return cam == 1 && key == "t";
  });
  EXPECT_THAT(loadError(path), HasSubstr("cameras[1].t: missing field"));
}

// The load error of the example rig written as `file` with camera `cam`'s field `key` set to
// `value`.
std::string errorWithField(const std::string& file, int cam, const std::string& key,
                           const cv::Mat& value) {
  const testing::TempDir tmp("handscan_test");
  return loadError(writeRigWith(tmp / file, [&](int c, const std::string& k, auto& f) {
    if (c != cam || k != key) return false;
    f << key << value;
    return true;
  }));
}

TEST(Calibration, RejectsWrongShape) {
  EXPECT_THAT(errorWithField("shape.yaml", 2, "K", cv::Mat::eye(2, 3, CV_64F)),
              HasSubstr("cameras[2].K: wrong shape 2x3, expected 3x3"));
}

TEST(Calibration, RejectsDistortionOfWrongLength) {
  EXPECT_THAT(errorWithField("dist.yaml", 0, "dist", cv::Mat::zeros(1, 4, CV_64F)),
              HasSubstr("cameras[0].dist: wrong shape 1x4"));
}

TEST(Calibration, RejectsNonRotation) {
  EXPECT_THAT(errorWithField("rot.yaml", 1, "R", cv::Mat(cv::Mat::eye(3, 3, CV_64F) * 1.1)),
              HasSubstr("cameras[1].R: not a rotation"));
}

TEST(Calibration, RejectsReflection) {
  const testing::TempDir tmp("handscan_test");
  const auto path = writeRigWith(tmp / "refl.yaml", [](int cam, const std::string& key, auto& f) {
    if (cam != -1 || key != "R") return false;
    cv::Mat R = cv::Mat::eye(3, 3, CV_64F);
    R.at<double>(2, 2) = -1;
    f << "R" << R;
    return true;
  });
  EXPECT_THAT(loadError(path), HasSubstr("projector.R: not a rotation"));
}

TEST(Calibration, RejectsBadRoleAndSize) {
  const testing::TempDir tmp("handscan_test");
  auto path = writeRigWith(tmp / "role.yaml", [](int cam, const std::string& key, auto& f) {
    if (cam != 0 || key != "role") return false;
    f << "role"
      << "camera";
    return true;
  });
  EXPECT_THAT(loadError(path),
              HasSubstr("cameras[0].role: expected scanner or marker, got 'camera'"));
  path = writeRigWith(tmp / "width.yaml", [](int cam, const std::string& key, auto& f) {
    if (cam != 2 || key != "width") return false;
    f << "width" << -5;
    return true;
  });
  EXPECT_THAT(loadError(path), HasSubstr("cameras[2].width: must be positive, got -5"));
}

TEST(Calibration, RejectsUnreadableFile) {
  const testing::TempDir tmp("handscan_test");
  const fs::path path = tmp / "garbage.yaml";
  {
    std::ofstream f(path);
    f << "%YAML:1.0\ncameras: [ {name: a, \n";
  }
  EXPECT_THAT(loadError(path), HasSubstr(path.string()));
  EXPECT_THAT(loadError("/nonexistent/rig.yaml"), HasSubstr("/nonexistent/rig.yaml"));
}

// The independent reference: OpenCV's own projectPoints on the same calibration.
TEST(Calibration, ProjectionAgreesWithOpenCv) {
  const PinholeModel cam = exampleCamera();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-120, 120);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 500; ++i)
    pts.emplace_back(u(rng), u(rng), u(rng));
  cv::Mat K, R, rvec, t, dist;
  cv::eigen2cv(cam.K, K);
  cv::eigen2cv(cam.R, R);
  cv::Rodrigues(R, rvec);
  cv::eigen2cv(cam.t, t);
  Eigen::Matrix<double, 1, 5> d = cam.dist.transpose();
  cv::eigen2cv(d, dist);
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, rvec, t, K, dist, ref);
  for (size_t i = 0; i < pts.size(); ++i) {
    const auto p = cam.project({pts[i].x, pts[i].y, pts[i].z});
    ASSERT_TRUE(p);
    EXPECT_NEAR(p->x(), ref[i].x, 1e-6);
    EXPECT_NEAR(p->y(), ref[i].y, 1e-6);
  }
}

TEST(Calibration, PixelRayInvertsProjection) {
  const PinholeModel cam = exampleCamera();
  for (double v = 0; v < cam.height; v += 97)
    for (double u = 0; u < cam.width; u += 113) {
      const Eigen::Vector3d x = cam.center() + 480 * cam.pixelRay(u, v);
      const auto p = cam.project(x);
      ASSERT_TRUE(p);
      EXPECT_NEAR(p->x(), u, 1e-6);
      EXPECT_NEAR(p->y(), v, 1e-6);
    }
}

// What OpenCV 4.6's YAML parser would loop on is refused first, naming the line (the fuzzer's
// timeout: a top-level '-' after a key, a NUL in the directive line).
TEST(Calibration, RefusesALayoutOpenCvWouldHangOnNamingTheLine) {
  const testing::TempDir dir("handscan_layout");
  const RigCalibration rig = exampleRig();
  saveRig(rig, dir / "good.yaml");
  std::stringstream text;
  text << std::ifstream(dir / "good.yaml").rdbuf();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {text.str() + "p:\n-\n", "expected a top-level key at the start of the line (got '-')"},
      {text.str() + "s\n", "expected a top-level key at the start of the line (got 's')"},
      {std::string("%YAML:1.\0\ncameras:\n", 19), "line 1: a control character"},
  };
  for (const auto& [body, want] : cases) {
    std::ofstream(dir / "bad.yaml", std::ios::binary) << body;
    try {
      loadRig(dir / "bad.yaml");
      ADD_FAILURE() << "loaded: " << want;
    } catch (const CalibrationError& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr(want));
      EXPECT_THAT(e.what(), ::testing::HasSubstr((dir / "bad.yaml").string()));
    }
  }
  EXPECT_EQ(loadRig(dir / "good.yaml").cameras.size(), rig.cameras.size());
}

}  // namespace
}  // namespace handscan
