// One skin model at default detail, built once per test binary (meshing takes seconds).
#pragma once

#include <memory>

#include "simulator/hand_geometry.h"
#include "simulator/skin.h"

namespace handscan::sim::testing {

inline const SkinModel& defaultSkin() {
  static const HandGeometry hand = HandGeometry::load(HandGeometry::defaultPath());
  static const SkinModel skin(hand, SkinOptions{voxelForDetail(2), 2.0});
  return skin;
}

}  // namespace handscan::sim::testing
