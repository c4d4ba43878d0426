#include "simulator/motion.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include "core/rigid.h"
#include "simulator/draws.h"

namespace handscan::sim {
namespace {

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

// Survey amplitudes (radians): the roll reaches palm up but for the last 15°, which a
// subject turning forearm and shoulder together still manages.
constexpr double kSurveyRoll = 165 * kDeg;
constexpr double kSurveyYaw = 25 * kDeg;
constexpr double kSurveyPitch = 20 * kDeg;
constexpr double kSurveyDriftMm = 5;

// 0 → 1 at s = 1/4 → −1 at 3/4 → 0 at 1, linear in between; period 1.
double triangleWave(double s) {
  const double u = s - std::floor(s);
  if (u < 0.25) return 4 * u;
  if (u < 0.75) return 2 - 4 * u;
  return 4 * u - 4;
}

// The centre of the two palm boxes in the reference pose (mm, world), where the cameras aim:
// turning the hand about it keeps the fingertips as far from there as in the reference pose.
Eigen::Vector3d palmCentre(const HandGeometry& hand) {
  Eigen::AlignedBox3d box;
  for (const char* name : {"P1", "P2"}) {
    const SegmentGeometry& s = hand.segments()[hand.segmentIndex(name)];
    for (int c = 0; c < 8; ++c)
      box.extend(s.reference * Eigen::Vector3d((c & 1) ? s.box_max.x() : s.box_min.x(),
                                               (c & 2) ? s.box_max.y() : s.box_min.y(),
                                               (c & 4) ? s.box_max.z() : s.box_min.z()));
  }
  return box.center();
}

// See motion.h. Index ≥ 1 and count ≥ 2.
HandPose surveyPose(const HandGeometry& hand, int index, int count, uint64_t seed) {
  HandPose pose = referencePose(hand);
  auto seg = [&](const char* name) -> SegmentGeometry const& {
    return hand.segments()[hand.segmentIndex(name)];
  };
  auto angle = [&](const char* name) -> Eigen::Vector3d& {
    return pose.angles[hand.segmentIndex(name)];
  };
  // Position along the roll sweep, in (0, 1). The triangle wave gives the same roll at s and at
  // 1/2 − s; sampling at (k − 1/2) / M for an odd number M of moving poses, (k − 1/4) / M for an
  // even one, puts the falling half's roll angles midway between the rising half's, so that
  // together they are evenly spaced, 330° / M apart, whatever the pose count.
  const int moving = count - 1;
  const double s = (index - 0.5 + (moving % 2 == 0 ? 0.25 : 0.0)) / moving;
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  // Per clip: rates and phases of the slower waves, the same for every pose of a seed.
  std::mt19937_64 clip_rng(seed * 0x9E3779B97F4A7C15ull ^ 0x7375727665790000ull);
  const double yaw_cycles = 1.6 + 0.2 * uni(clip_rng), yaw_phase = M_PI * uni(clip_rng);
  const double pitch_cycles = 2.3 + 0.2 * uni(clip_rng), pitch_phase = M_PI * uni(clip_rng);
  const double flex_cycles = 2.0 + 0.5 * uni(clip_rng), flex_phase = uni(clip_rng);
  const double spread_cycles = 1.5 + 0.3 * uni(clip_rng), spread_phase = M_PI * uni(clip_rng);
  const double thumb_cycles = 1.3 + 0.3 * uni(clip_rng), thumb_phase = uni(clip_rng);
  const double wrist_cycles = 1.1 + 0.2 * uni(clip_rng), wrist_phase = M_PI * uni(clip_rng);
  // Per pose: variety on every joint.
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(index));

  for (const Digit& d : kFingers) {
    const double u =
        0.6 * sin2(M_PI * (s * flex_cycles + flex_phase - d.phase)) * (0.75 + 0.25 * uni(rng));
    angle(d.proximal)[0] = 0.8 * u * seg(d.proximal).flex_max;
    angle(d.middle)[0] = 0.85 * u * seg(d.middle).flex_max;
    angle(d.distal)[0] = 0.7 * u * seg(d.distal).flex_max;
  }
  double spread = std::sin(2 * M_PI * s * spread_cycles + spread_phase);
  if (spread < 0) spread *= 0.3;  // closing is limited: neighbouring fingers touch
  for (const Digit& d : kFingers)
    angle(d.proximal)[1] = 0.7 * d.spread * spread * seg(d.proximal).abd_max;
  angle("T3")[1] += 0.4 * spread * seg("T3").abd_max;
  const double opposition = 0.5 * sin2(M_PI * (s * thumb_cycles + thumb_phase));
  angle("T3")[0] += 0.8 * opposition * seg("T3").flex_max;
  angle("T3")[1] += -0.5 * opposition * seg("T3").abd_max;
  angle("T3")[2] += 30 * kDeg * opposition;
  angle("T2")[0] += 0.6 * opposition * seg("T2").flex_max;
  angle("T1")[0] += 0.5 * opposition * seg("T1").flex_max;
  angle("P2")[0] += 0.6 * opposition * seg("P2").flex_max;
  angle("P1")[0] = 0.3 * std::sin(2 * M_PI * s * wrist_cycles + wrist_phase) * seg("P1").flex_max;
  angle("P1")[1] = 0.4 * std::sin(4 * M_PI * s + wrist_phase) * seg("P1").abd_max;
  for (size_t i = 1; i < pose.angles.size(); ++i) {
    const auto& g = hand.segments()[i];
    pose.angles[i][0] += 0.06 * g.flex_max * uni(rng);
    pose.angles[i][1] += 0.08 * g.abd_max * uni(rng);
    pose.angles[i][0] = std::max(pose.angles[i][0], -0.1 * g.flex_max);
  }

  const double roll = kSurveyRoll * triangleWave(s);
  const double yaw = kSurveyYaw * std::sin(2 * M_PI * s * yaw_cycles + yaw_phase);
  const double pitch = kSurveyPitch * std::sin(2 * M_PI * s * pitch_cycles + pitch_phase);
  const Eigen::Vector3d centre = palmCentre(hand);
  const Eigen::Vector3d drift = kSurveyDriftMm * drawZyx([&] { return uni(rng); });
  pose.root_motion =
      Eigen::Translation3d(centre + drift) * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
      Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
      Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()) * Eigen::Translation3d(-centre);
  solvePose(hand, pose);
  return pose;
}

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
  static const std::vector<std::string> names = {"mixed",      "flex-wave", "spread",
                                                 "opposition", "wrist",     "survey"};
  return names;
}

bool isMotionName(const std::string& name) {
  for (const auto& n : motionNames())
    if (n == name) return true;
  return false;
}

std::string motionNameList() {
  std::string list;
  for (const auto& n : motionNames())
    list += (list.empty() ? "" : ", ") + n;
  return list;
}

HandPose scriptedPose(const HandGeometry& hand, const std::string& motion, int index, int count,
                      uint64_t seed) {
  if (!isMotionName(motion))
    throw std::invalid_argument("motion: unknown '" + motion + "' (known: " + motionNameList() +
                                ")");
  if (index == 0 || count < 2) return referencePose(hand);
  if (motion == "survey") return surveyPose(hand, index, count, seed);
  HandPose pose = referencePose(hand);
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
