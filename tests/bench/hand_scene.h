// What the benchmarks of one executable share: the scene they render (the default hand and
// skin on the default rig with its stripe pattern, at one frame of the 20-frame "mixed"
// motion), a renderer set up on it, and the time of one call of a piece of work.
#pragma once

#include <chrono>

#include "simulator/hand_geometry.h"
#include "simulator/motion.h"
#include "simulator/renderer.h"
#include "simulator/rig_layout.h"
#include "simulator/skin.h"

namespace handscan::sim {

struct HandScene {
  explicit HandScene(int frame) : pose(scriptedPose(hand, "mixed", frame, 20, 1)) {}

  // `r` drawing `posed` (this scene's skin at its pose) lit by the rig's projector.
  void setUp(SceneRenderer& r, const PosedSkin& posed) const {
    r.setScene(posed.mesh, posed.normals, skin.reference().vertices, skin.markerDisks(pose));
    r.setProjector(rig.projector, &pattern);
  }

  HandGeometry hand = HandGeometry::load(HandGeometry::defaultPath());
  SkinModel skin{hand, SkinOptions{}};
  RigCalibration rig = makeRig(RigOptions{});
  StripePattern pattern;
  HandPose pose;
};

// Seconds per call of f over `reps` calls.
template <class F>
double secondsPerCall(F&& f, int reps) {
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < reps; ++i)
    f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / reps;
}

}  // namespace handscan::sim
