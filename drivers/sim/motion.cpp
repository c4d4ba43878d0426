#include "drivers/sim/motion.h"

#include <cmath>
#include <random>
#include <stdexcept>

namespace handscan::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix3d localRotation(const Eigen::Vector3d& a) {
  return (Eigen::AngleAxisd(a[1], Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(a[0], Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(a[2], Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

double sin2(double x) {
  const double s = std::sin(x);
  return s * s;
}

struct Digit {
  const char* proximal;
  const char* middle;
  const char* distal;
  double phase;   // flexion wave delay (fraction of a cycle)
  double spread;  // abduction share when spreading (+ towards the thumb)
};
constexpr Digit kFingers[] = {{"I3", "I2", "I1", 0.0, 1.0},
                              {"M3", "M2", "M1", 0.12, 0.15},
                              {"R3", "R2", "R1", 0.24, -0.6},
                              {"L3", "L2", "L1", 0.36, -1.0}};

}  // namespace

void solvePose(const HandGeometry& hand, HandPose& pose) {
  const auto& segs = hand.segments();
  pose.world_from_segment.resize(segs.size());
  for (size_t i = 0; i < segs.size(); ++i) {
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    local.linear() = localRotation(pose.angles[i]);
    if (segs[i].parent < 0) {
      pose.world_from_segment[i] = pose.root_motion * segs[i].reference * local;
    } else {
      const auto& parent = segs[segs[i].parent];
      pose.world_from_segment[i] = pose.world_from_segment[segs[i].parent] *
                                   (parent.reference.inverse() * segs[i].reference) * local;
    }
  }
}

HandPose referencePose(const HandGeometry& hand) {
  HandPose p;
  p.angles.assign(hand.segments().size(), Eigen::Vector3d::Zero());
  solvePose(hand, p);
  return p;
}

const std::vector<std::string>& motionNames() {
  static const std::vector<std::string> names = {"mixed", "flex-wave", "spread", "opposition",
                                                 "wrist"};
  return names;
}

bool isMotionName(const std::string& name) {
  for (const auto& n : motionNames())
    if (n == name) return true;
  return false;
}

HandPose scriptedPose(const HandGeometry& hand, const std::string& motion, int index, int count,
                      uint64_t seed) {
  if (!isMotionName(motion)) throw std::invalid_argument("motion: unknown '" + motion + "'");
  HandPose pose = referencePose(hand);
  if (index == 0 || count < 2) return pose;
  const double t = static_cast<double>(index) / (count - 1);  // (0, 1]
  auto seg = [&](const char* name) -> SegmentGeometry const& {
    return hand.segments()[hand.segmentIndex(name)];
  };
  auto angle = [&](const char* name) -> Eigen::Vector3d& {
    return pose.angles[hand.segmentIndex(name)];
  };
  const bool mixed = motion == "mixed";
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index));
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double mix = mixed ? 0.5 + 0.5 * std::abs(uni(rng)) : 1.0;

  if (motion == "flex-wave" || mixed) {
    const double cycles = mixed ? 1.0 + 0.5 * uni(rng) : 2.0;
    for (const Digit& d : kFingers) {
      const double u = sin2(M_PI * (t * cycles - d.phase)) * mix;
      angle(d.proximal)[0] = 0.8 * u * seg(d.proximal).flex_max;
      angle(d.middle)[0] = 0.85 * u * seg(d.middle).flex_max;
      angle(d.distal)[0] = 0.7 * u * seg(d.distal).flex_max;
    }
  }
  if (motion == "spread" || mixed) {
    double u = std::sin(2 * M_PI * t * (mixed ? 1.5 : 1.0));
    if (u < 0) u *= 0.3;  // closing is limited: neighbouring fingers touch
    for (const Digit& d : kFingers)
      angle(d.proximal)[1] = d.spread * u * seg(d.proximal).abd_max;
    angle("T3")[1] += 0.6 * u * seg("T3").abd_max;
  }
  if (motion == "opposition" || mixed) {
    const double u = 0.75 * sin2(M_PI * t * (mixed ? 1.3 : 1.0)) * mix;
    angle("T3")[0] += 0.8 * u * seg("T3").flex_max;
    angle("T3")[1] += -0.5 * u * seg("T3").abd_max;
    angle("T3")[2] += 30 * kDeg * u;
    angle("T2")[0] += 0.6 * u * seg("T2").flex_max;
    angle("T1")[0] += 0.5 * u * seg("T1").flex_max;
    angle("P2")[0] += 0.6 * u * seg("P2").flex_max;
    angle("L3")[0] += 0.3 * u * seg("L3").flex_max;
  }
  if (motion == "wrist" || mixed) {
    const double u = std::sin(2 * M_PI * t * (mixed ? 0.7 : 1.0));
    angle("P1")[0] = (mixed ? 0.5 : 0.8) * u * seg("P1").flex_max;
    angle("P1")[1] = 0.5 * std::sin(4 * M_PI * t) * seg("P1").abd_max;
  }
  if (mixed) {
    // Seeded per-pose variety on every joint, like a subject asked for "various postures".
    for (size_t i = 1; i < pose.angles.size(); ++i) {
      const auto& s = hand.segments()[i];
      pose.angles[i][0] += 0.08 * s.flex_max * uni(rng);
      pose.angles[i][1] += 0.1 * s.abd_max * uni(rng);
      pose.angles[i][0] = std::max(pose.angles[i][0], -0.1 * s.flex_max);
    }
  }
  // The whole hand drifts and turns a little inside the measuring volume.
  const double drift = mixed ? uni(rng) : std::sin(2 * M_PI * t);
  pose.root_motion =
      Eigen::Translation3d(12 * drift, 8 * std::sin(3 * t + (mixed ? uni(rng) : 0)), 6 * drift) *
      Eigen::AngleAxisd(10 * kDeg * drift, Eigen::Vector3d(0.3, 1, 0.2).normalized());
  solvePose(hand, pose);
  return pose;
}

}  // namespace handscan::sim
