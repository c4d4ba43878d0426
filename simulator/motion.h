// Hand poses and the deterministic (seeded) motion scripts that generate them.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "simulator/hand_geometry.h"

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
std::string motionNameList();  // "mixed, flex-wave, …", for help texts and errors

// Pose `index` of `count` of a script; pose 0 is always the reference pose. Throws
// std::invalid_argument for an unknown motion, naming it and the known ones.
//
// `survey` turns the whole hand (the root W) about its palm centre: roll about the forearm axis
// (world x; positive = supination, thumb side up) sweeps ±165° in a triangle wave 0 → +165° →
// −165° → 0 over the clip, sampled so that the rising and the falling halves interleave and
// the roll angles are evenly spaced whatever the pose count; yaw (about z, ±25°) and pitch (about
// y, ±20°) follow slower seeded waves, the palm centre drifts ±5 mm, and the fingers, thumb and
// wrist flex and spread moderately with seeded variety. It exists so that the scanner cameras,
// which only see what the projector lights from above, see the palm and the sides of the hand as
// well.
HandPose scriptedPose(const HandGeometry& hand, const std::string& motion, int index, int count,
                      uint64_t seed);

}  // namespace handscan::sim
