// Random draws of the simulator in an order fixed by the code, not by the compiler.
#pragma once

#include <Eigen/Core>

namespace handscan::sim {

// Three draws as a vector, z drawn first, then y, then x: the order in which g++ evaluated
// `Eigen::Vector3d(draw(), draw(), draw())` and `a * draw() * ax + b * draw() * ay + ...` when
// the clips and figures of earlier releases were made. A call's arguments and an overloaded
// operator's operands are evaluated in an unspecified order; clang takes the other one, and
// drew other rigs, poses and boards from the same seed (make asan, issue 21).
template <class Draw>
Eigen::Vector3d drawZyx(Draw&& draw) {
  const double z = draw(), y = draw(), x = draw();
  return {x, y, z};
}

}  // namespace handscan::sim
