#include "simulator/rig_layout.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "core/rigid.h"
#include "simulator/draws.h"

namespace handscan::sim {
namespace {}  // namespace

PinholeModel lookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target,
                    const Eigen::Vector3d& up, double roll) {
  const Eigen::Vector3d z = (target - center).normalized();
  Eigen::Vector3d hint = -up;
  if (std::abs(hint.normalized().dot(z)) > 0.95) hint = Eigen::Vector3d::UnitX();
  Eigen::Vector3d x = hint.cross(z).normalized();
  Eigen::Vector3d y = z.cross(x);
  const Eigen::AngleAxisd r(roll, z);
  x = r * x;
  y = r * y;
  PinholeModel p;
  p.R.row(0) = x.transpose();
  p.R.row(1) = y.transpose();
  p.R.row(2) = z.transpose();
  p.t = -p.R * center;
  return p;
}

RigCalibration makeRig(const RigOptions& o) {
  if (o.cameras < 2 || o.cameras > 200)
    throw std::invalid_argument("cameras: must be 2..200, got " + std::to_string(o.cameras));
  if (o.width < 16 || o.height < 16)
    throw std::invalid_argument("width/height: too small (" + std::to_string(o.width) + "x" +
                                std::to_string(o.height) + ")");
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(-1, 1);

  RigCalibration rig;
  // Projector above the back of the hand, slightly forward. The stripes run across the fingers,
  // so that a scan line along a finger crosses enough of them to decode.
  const Eigen::Vector3d projector_target = kVolumeCenter + Eigen::Vector3d(20, 0, 0);
  const Eigen::Vector3d projector_center =
      projector_target + 560 * Eigen::Vector3d(0.15, -0.2, 1).normalized();
  rig.projector = lookAt(projector_center, projector_target, Eigen::Vector3d::UnitY());
  rig.projector.width = o.projector_width;
  rig.projector.height = o.projector_height;
  const double fp = 2000.0 * o.projector_width / 1280.0;
  rig.projector.K << fp, 0, (o.projector_width - 1) / 2.0, 0, fp, (o.projector_height - 1) / 2.0, 0,
      0, 1;
  if (o.distortion) rig.projector.dist << -0.02, 0.005, 0, 0, 0;

  // A Fibonacci dome, minus the cone where the forearm leaves the volume (-x).
  std::vector<Eigen::Vector3d> dirs;
  for (int n = o.cameras; dirs.size() < static_cast<size_t>(o.cameras); ++n) {
    dirs.clear();
    const double golden = M_PI * (3 - std::sqrt(5.0));
    for (int i = 0; i < n; ++i) {
      const double z = 1 - 2 * (i + 0.5) / n;
      const double r = std::sqrt(1 - z * z);
      const Eigen::Vector3d d(r * std::cos(i * golden), r * std::sin(i * golden), z);
      if (d.dot(-Eigen::Vector3d::UnitX()) < std::cos(40 * kDeg)) dirs.push_back(d);
    }
  }
  dirs.resize(o.cameras);
  const double f = 2667.0 * o.width / 1600.0;
  for (size_t i = 0; i < dirs.size(); ++i) {
    CameraCalibration cam;
    char name[32];
    std::snprintf(name, sizeof name, "cam_%02zu", i);
    cam.name = name;
    const Eigen::Vector3d target = kVolumeCenter + 5 * drawZyx([&] { return uni(rng); });
    static_cast<PinholeModel&>(cam) = lookAt(kVolumeCenter + o.distance_mm * dirs[i], target,
                                             Eigen::Vector3d::UnitZ(), 8 * kDeg * uni(rng));
    cam.width = o.width;
    cam.height = o.height;
    const double fx = f * (1 + 0.01 * uni(rng));
    cam.K << fx, 0, (o.width - 1) / 2.0 + 0.004 * o.width * uni(rng), 0,
        fx * (1 + 0.001 * uni(rng)), (o.height - 1) / 2.0 + 0.004 * o.height * uni(rng), 0, 0, 1;
    if (o.distortion)
      cam.dist << -0.085 + 0.035 * uni(rng), 0.05 + 0.03 * uni(rng), 3e-4 * uni(rng),
          3e-4 * uni(rng), 0;
    rig.cameras.push_back(cam);
  }
  // Scanner cameras: the ones that triangulate the stripes well. What counts is the angle
  // between camera and projector across the stripes (in the plane normal to the stripe
  // direction): a camera displaced along the stripes sees them where the projector casts them
  // whatever the depth. About 30° across, and within 72° of the projector overall so that the
  // camera looks at the lit side of the hand.
  const Eigen::Vector3d pdir = (projector_center - kVolumeCenter).normalized();
  const Eigen::Vector3d along = rig.projector.R.row(1).transpose();  // stripe direction
  auto across = [&](const Eigen::Vector3d& d) { return (d - along * along.dot(d)).normalized(); };
  std::vector<std::pair<double, size_t>> score;
  for (size_t i = 0; i < dirs.size(); ++i) {
    const double angle = std::acos(std::clamp(dirs[i].dot(pdir), -1.0, 1.0)) / kDeg;
    const double in_plane =
        std::acos(std::clamp(across(dirs[i]).dot(across(pdir)), -1.0, 1.0)) / kDeg;
    score.emplace_back(std::abs(in_plane - 30) + (angle > 72 || in_plane < 12 ? 1e3 : 0), i);
  }
  std::sort(score.begin(), score.end());
  for (int k = 0; k < std::min(o.scanners, o.cameras); ++k)
    rig.cameras[score[k].second].role = CameraRole::kScanner;
  return rig;
}

}  // namespace handscan::sim
