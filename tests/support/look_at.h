// Test rigs' devices placed by hand: a camera or projector at `centre` (mm) looking at the
// origin, the world's +Y up in its image; sets the model's world-to-device R and t.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace handscan::testing {

template <typename Device>
void lookAtOrigin(const Eigen::Vector3d& centre, Device* m) {
  const Eigen::Vector3d z = -centre.normalized();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
  m->R.row(0) = x;
  m->R.row(1) = z.cross(x);
  m->R.row(2) = z;
  m->t = -m->R * centre;
}

}  // namespace handscan::testing
