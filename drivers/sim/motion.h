// Hand poses and the deterministic (seeded) motion scripts that generate them.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "drivers/sim/hand_geometry.h"

namespace handscan::sim {

struct HandPose {
  // Per segment, relative to its parent, radians: flexion (about the segment's y, positive
  // towards the palm), abduction (about z, positive towards the thumb side), twist (about x).
  std::vector<Eigen::Vector3d> angles;
  Eigen::Isometry3d root_motion = Eigen::Isometry3d::Identity();  // world motion of the wrist
  std::vector<Eigen::Isometry3d> world_from_segment;              // filled by solvePose
};

// Fills world_from_segment from angles and root_motion (forward kinematics on the tree).
void solvePose(const HandGeometry& hand, HandPose& pose);
HandPose referencePose(const HandGeometry& hand);

const std::vector<std::string>& motionNames();  // "mixed" (default) first
bool isMotionName(const std::string& name);

// Pose `index` of `count` of a script; pose 0 is always the reference pose.
HandPose scriptedPose(const HandGeometry& hand, const std::string& motion, int index, int count,
                      uint64_t seed);

}  // namespace handscan::sim
