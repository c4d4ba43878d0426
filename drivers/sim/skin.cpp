#include "drivers/sim/skin.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <spdlog/spdlog.h>

#include "drivers/sim/level_set_mesh.h"

namespace handscan::sim {
namespace {

constexpr double kWrinkleWavelength = 4.0;  // mm, folds on the extensor side
constexpr double kMaxDeform = 5.0;           // mm, clamp of the summed displacement
constexpr double kSkinBlend = 4.0;           // mm, widest skinning blend band

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

}  // namespace

double voxelForDetail(int level) {
  switch (level) {
    case 1: return 1.5;
    case 2: return 1.0;
    case 3: return 0.7;
    case 4: return 0.5;
    default: throw std::invalid_argument("detail: must be 1..4, got " + std::to_string(level));
  }
}

std::vector<Eigen::Vector3f> vertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3f> n(mesh.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3f a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    const Eigen::Vector3f fn = (b - a).cross(c - a);  // area-weighted
    n[t[0]] += fn;
    n[t[1]] += fn;
    n[t[2]] += fn;
  }
  for (auto& v : n) v.normalize();
  return n;
}

SkinModel::SkinModel(const HandGeometry& hand, const SkinOptions& options)
    : hand_(hand), options_(options) {
  const double voxel = options.voxel_mm;
  reference_ = meshLevelSet([this](const Eigen::Vector3d& p) { return hand_.field(p); },
                            hand_.bounds(4 + 4 * voxel), voxel);
  reference_normals_ = vertexNormals(reference_);
  const auto& segs = hand_.segments();
  const size_t nv = reference_.vertices.size();
  vertex_segment_.assign(nv, 0);
  influence_.resize(nv);
  std::vector<std::vector<JointTerm>> terms(nv);
  tbb::parallel_for(size_t{0}, nv, [&](size_t v) {
    const Eigen::Vector3d x = reference_.vertices[v].cast<double>();
    std::vector<double> d(segs.size());
    int primary = 0;
    for (size_t i = 0; i < segs.size(); ++i) {
      d[i] = hand_.primitiveDistance(static_cast<int>(i), x);
      if (d[i] < d[primary]) primary = static_cast<int>(i);
    }
    vertex_segment_[v] = primary;
    // Linear-blend skinning weights: 1 for the nearest segment, falling to 0 for a blend
    // partner whose primitive is kSkinBlend (or its blend radius) farther away.
    Influence inf;
    inf.segment[0] = primary;
    inf.weight[0] = 1.f;
    std::vector<std::pair<float, int>> cand;
    for (int q : hand_.partners(primary)) {
      const double beta = std::min(kSkinBlend, hand_.blendRadius(primary, q));
      const double w = std::pow(std::max(0.0, 1.0 - (d[q] - d[primary]) / beta), 2);
      if (w > 1e-4) cand.emplace_back(static_cast<float>(w), q);
    }
    std::sort(cand.rbegin(), cand.rend());
    float sum = 1.f;
    for (size_t k = 0; k < cand.size() && k < 2; ++k) {
      inf.segment[k + 1] = cand[k].second;
      inf.weight[k + 1] = cand[k].first;
      sum += cand[k].first;
    }
    for (auto& w : inf.weight) w /= sum;
    influence_[v] = inf;
    // The deformation terms of the joints next to this vertex (docs/sim.md).
    for (size_t c = 0; c < segs.size(); ++c) {
      const auto& child = segs[c];
      if (child.parent < 0) continue;
      if (primary != static_cast<int>(c) && primary != child.parent) continue;
      const Eigen::Vector3d l = child.reference.inverse() * x;
      const double R = child.joint_support;
      if (std::abs(l.x()) >= R) continue;
      const double g = std::pow(1 - (l.x() / R) * (l.x() / R), 2);
      double lateral = 1, side;
      if (child.shape == ShapeType::kCone) {
        const double rho = std::hypot(l.y(), l.z());
        lateral = 1 - smoothstep(1.3 * child.half_thickness, 2.0 * child.half_thickness, rho);
        side = l.z() / std::max(rho, 1e-9);
      } else {
        side = std::clamp(l.z() / child.half_thickness, -1.0, 1.0);
      }
      const double flexor = smoothstep(0.1, 0.7, -side);
      const double extensor = smoothstep(0.1, 0.7, side) *
                              (0.6 + 0.4 * std::cos(2 * M_PI * l.x() / kWrinkleWavelength));
      const double b = g * lateral * (child.bulge * flexor - child.fold * extensor);
      if (std::abs(b) > 1e-6)
        terms[v].push_back({static_cast<int>(v), static_cast<int>(c), static_cast<float>(b)});
    }
  });
  for (auto& t : terms) joint_terms_.insert(joint_terms_.end(), t.begin(), t.end());
  triangle_segment_.resize(reference_.triangles.size());
  for (size_t i = 0; i < reference_.triangles.size(); ++i) {
    const auto& t = reference_.triangles[i];
    const int a = vertex_segment_[t[0]], b = vertex_segment_[t[1]], c = vertex_segment_[t[2]];
    triangle_segment_[i] = (b == c) ? b : a;
  }
  placeMarkers();
}

void SkinModel::placeMarkers() {
  const auto& segs = hand_.segments();
  const double rm = options_.marker_radius;
  segment_markers_.assign(segs.size(), {});
  // Finds the skin along a ray from a point inside the reference hand.
  auto toSkin = [&](const Eigen::Vector3d& inside, const Eigen::Vector3d& dir) {
    double lo = 0, hi = 40;
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (hand_.field(inside + mid * dir) < 0 ? lo : hi) = mid;
    }
    return Eigen::Vector3d(inside + 0.5 * (lo + hi) * dir);
  };
  for (size_t s = 0; s < segs.size(); ++s) {
    const auto& seg = segs[s];
    // (x, y) in the segment frame where a ray starts, and the angle around x from dorsal.
    std::vector<std::pair<Eigen::Vector3d, double>> spots;
    if (seg.shape == ShapeType::kCone) {
      double distal_support = 0;
      for (size_t c = 0; c < segs.size(); ++c)
        if (segs[c].parent == static_cast<int>(s) && segs[c].shape == ShapeType::kCone)
          distal_support = std::max(distal_support, segs[c].joint_support);
      const double axis = (seg.to - seg.reference.translation()).norm();
      const double margin = rm + 1.5;
      double lo = std::max(seg.joint_support, kSkinBlend) + margin;
      double hi = seg.is_tip ? axis + 0.2 * seg.r1
                             : axis - std::max(distal_support, kSkinBlend) - margin;
      if (hi < lo) {
        spdlog::warn("sim: segment {} is short for markers on its rigid part", seg.name);
        lo = hi = 0.5 * axis;
      }
      auto at = [&](double f) { return Eigen::Vector3d(lo + f * (hi - lo), 0, 0); };
      spots = {{at(0.0), 0.0}, {at(1.0), 0.0}, {at(0.35), 70.0}, {at(0.65), -70.0}};
    } else if (seg.shape == ShapeType::kBox) {
      auto at = [&](double fx, double fy) {
        return Eigen::Vector3d(seg.box_min.x() + fx * (seg.box_max.x() - seg.box_min.x()),
                               seg.box_min.y() + fy * (seg.box_max.y() - seg.box_min.y()), 0);
      };
      spots = {{at(0.25, 0.3), 0.0}, {at(0.75, 0.25), 0.0}, {at(0.5, 0.75), 0.0},
               {at(0.78, 0.7), 0.0}};
    } else {
      spots = {{{-18, 0, 0}, 0.0}, {{-42, 0, 0}, 0.0}, {{-28, 0, 0}, 60.0}, {{-35, 0, 0}, -60.0}};
    }
    for (size_t k = 0; k < spots.size(); ++k) {
      const double ang = spots[k].second * M_PI / 180.0;
      const Eigen::Vector3d dir_local(0, std::sin(ang), std::cos(ang));
      const Eigen::Vector3d start = seg.reference * spots[k].first;
      const Eigen::Vector3d dir = seg.reference.linear() * dir_local;
      SimMarker m;
      m.segment = static_cast<int>(s);
      m.name = seg.name + "_" + std::to_string(k + 1);
      m.reference_position = toSkin(start, dir);
      m.reference_normal = hand_.fieldGradient(m.reference_position).normalized();
      m.local_position = seg.reference.inverse() * m.reference_position;
      segment_markers_[s].push_back(static_cast<int>(markers_.size()));
      markers_.push_back(m);
    }
  }
}

PosedSkin SkinModel::pose(const HandPose& pose) const {
  const auto& segs = hand_.segments();
  std::vector<Eigen::Isometry3f> motion(segs.size());
  for (size_t i = 0; i < segs.size(); ++i)
    motion[i] = (pose.world_from_segment[i] * segs[i].reference.inverse()).cast<float>();
  PosedSkin out;
  const size_t nv = reference_.vertices.size();
  out.deform_mm.assign(nv, 0.f);
  out.nonrigid_mm.resize(nv);
  for (const auto& term : joint_terms_) {
    const auto& child = segs[term.joint];
    const double f = std::clamp(pose.angles[term.joint][0] / child.flex_max, 0.0, 1.0);
    out.deform_mm[term.vertex] += static_cast<float>(f * term.bulge_mm);
  }
  out.mesh.triangles = reference_.triangles;
  out.mesh.vertices.resize(nv);
  tbb::parallel_for(size_t{0}, nv, [&](size_t v) {
    const Influence& inf = influence_[v];
    const Eigen::Vector3f& x = reference_.vertices[v];
    Eigen::Vector3f p = Eigen::Vector3f::Zero(), n = Eigen::Vector3f::Zero();
    for (int k = 0; k < 3 && inf.segment[k] >= 0; ++k) {
      p += inf.weight[k] * (motion[inf.segment[k]] * x);
      n += inf.weight[k] * (motion[inf.segment[k]].linear() * reference_normals_[v]);
    }
    float& d = out.deform_mm[v];
    d = std::clamp(d, static_cast<float>(-kMaxDeform), static_cast<float>(kMaxDeform));
    p += d * n.normalized();
    out.mesh.vertices[v] = p;
    out.nonrigid_mm[v] = (p - motion[vertex_segment_[v]] * x).norm();
  });
  out.normals = vertexNormals(out.mesh);
  return out;
}

HandModel SkinModel::handModel() const {
  std::vector<SegmentSpec> specs;
  for (const auto& s : hand_.segments()) specs.push_back({s.name, s.parent, {}});
  for (const auto& m : markers_) specs[m.segment].markers.push_back({m.name, m.local_position});
  return HandModel(std::move(specs));
}

}  // namespace handscan::sim
