#include "simulator/skin.h"

#include <spdlog/spdlog.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "simulator/level_set_mesh.h"

namespace handscan::sim {
namespace {

constexpr double kWrinkleWavelength = 4.0;  // mm, folds on the extensor side
constexpr double kSkinBlend = 4.0;          // mm, widest distance-rule skinning blend
constexpr double kJointBand = 3.0;          // mm, half width of the axial skinning band

}  // namespace

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

JointSides jointSides(const SegmentGeometry& child, const Eigen::Vector3d& l) {
  JointSides j;
  double side;
  if (child.shape == ShapeType::kCone) {
    const double rho = std::hypot(l.y(), l.z());
    j.lateral = 1 - smoothstep(1.3 * child.half_thickness, 2.0 * child.half_thickness, rho);
    side = l.z() / std::max(rho, 1e-9);
  } else {
    side = std::clamp(l.z() / child.half_thickness, -1.0, 1.0);
  }
  j.flexor = smoothstep(0.1, 0.7, -side);
  j.extensor = smoothstep(0.1, 0.7, side);
  return j;
}

double voxelForDetail(int level) {
  switch (level) {
    case 1:
      return 1.5;
    case 2:
      return 1.0;
    case 3:
      return 0.7;
    case 4:
      return 0.5;
    default:
      throw std::invalid_argument("detail: must be 1..4, got " + std::to_string(level));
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
  for (auto& v : n)
    v.normalize();
  return n;
}

SkinModel::Influence SkinModel::influenceAt(const Eigen::Vector3d& x) const {
  const auto& segs = hand_.segments();
  std::vector<double> d(segs.size());
  int primary = 0;
  for (size_t i = 0; i < segs.size(); ++i) {
    d[i] = hand_.primitiveDistance(static_cast<int>(i), x);
    if (d[i] < d[primary]) primary = static_cast<int>(i);
  }
  // Linear-blend skinning weights: 1 for the nearest segment, falling to 0 for a blend
  // partner whose primitive is kSkinBlend (or its blend radius) farther away.
  Influence inf;
  inf.segment[0] = primary;
  inf.weight[0] = 1.f;
  std::vector<std::pair<float, int>> cand;
  for (int q : hand_.partners(primary)) {
    const BlendPair& pair = *hand_.blend(primary, q);
    double w;
    if (pair.axial) {
      // Across the joint plane: the share of the other segment falls from 1/2 at the plane
      // to 0 at kJointBand on the primary's side.
      const double a = (segs[pair.b].reference.inverse() * x).x();  // + into the child
      const double child_share = smoothstep(-kJointBand, kJointBand, a);
      const double other = q == pair.b ? child_share : 1 - child_share;
      w = other / std::max(1 - other, 1e-9);  // relative to the primary's weight of 1
    } else {
      const double beta = std::min(kSkinBlend, pair.k);
      w = std::pow(std::max(0.0, 1.0 - (d[q] - d[primary]) / beta), 2);
    }
    if (w > 1e-4) cand.emplace_back(static_cast<float>(std::min(w, 1e4)), q);
  }
  std::sort(cand.rbegin(), cand.rend());
  float sum = 1.f;
  for (size_t k = 0; k < cand.size() && k < 2; ++k) {
    inf.segment[k + 1] = cand[k].second;
    inf.weight[k + 1] = cand[k].first;
    sum += cand[k].first;
  }
  for (auto& w : inf.weight)
    w /= sum;
  return inf;
}

void SkinModel::jointTermsAt(const Eigen::Vector3d& x, int primary, int vertex,
                             std::vector<JointTerm>& out) const {
  // The deformation terms of the joints next to this point (docs/sim.md).
  const auto& segs = hand_.segments();
  for (size_t c = 0; c < segs.size(); ++c) {
    const auto& child = segs[c];
    if (child.parent < 0) continue;
    if (primary != static_cast<int>(c) && primary != child.parent) continue;
    const Eigen::Vector3d l = child.reference.inverse() * x;
    const double R = child.joint_support;
    if (std::abs(l.x()) >= R) continue;
    const double g = std::pow(1 - (l.x() / R) * (l.x() / R), 2);
    const JointSides js = jointSides(child, l);
    const double extensor =
        js.extensor * (0.6 + 0.4 * std::cos(2 * M_PI * l.x() / kWrinkleWavelength));
    const double b = g * js.lateral * (child.bulge * js.flexor - child.fold * extensor);
    if (std::abs(b) > 1e-6) out.push_back({vertex, static_cast<int>(c), static_cast<float>(b)});
  }
}

bool SkinModel::rigidAt(const Eigen::Vector3d& x, int segment) const {
  const Influence inf = influenceAt(x);
  if (inf.segment[0] != segment || inf.segment[1] >= 0) return false;
  std::vector<JointTerm> terms;
  jointTermsAt(x, segment, 0, terms);
  return terms.empty();
}

SkinModel::SkinModel(const HandGeometry& hand, const SkinOptions& options)
    : hand_(hand), options_(options) {
  const double voxel = options.voxel_mm;
  reference_ = meshLevelSet([this](const Eigen::Vector3d& p) { return hand_.field(p); },
                            hand_.bounds(4 + 4 * voxel), voxel);
  reference_normals_ = vertexNormals(reference_);
  const size_t nv = reference_.vertices.size();
  vertex_segment_.assign(nv, 0);
  influence_.resize(nv);
  std::vector<std::vector<JointTerm>> terms(nv);
  tbb::parallel_for(size_t{0}, nv, [&](size_t v) {
    const Eigen::Vector3d x = reference_.vertices[v].cast<double>();
    influence_[v] = influenceAt(x);
    vertex_segment_[v] = influence_[v].segment[0];
    jointTermsAt(x, vertex_segment_[v], static_cast<int>(v), terms[v]);
  });
  for (auto& t : terms)
    joint_terms_.insert(joint_terms_.end(), t.begin(), t.end());
  placeMarkers();
}

void SkinModel::placeMarkers() {
  const auto& segs = hand_.segments();
  const double rm = options_.marker_radius;
  segment_markers_.assign(segs.size(), {});
  // Finds the skin along a ray from a point inside the reference hand.
  auto toSkin = [&](const Eigen::Vector3d& inside, const Eigen::Vector3d& dir) {
    double lo = 0, hi = 40;
    for (int i = 0; i < 50; ++i) {
      const double mid = 0.5 * (lo + hi);
      (hand_.field(inside + mid * dir) < 0 ? lo : hi) = mid;
    }
    return Eigen::Vector3d(inside + 0.5 * (lo + hi) * dir);
  };
  // A marker spot is usable when the whole disk (and a margin) sits on rigid skin of its
  // own segment: no skinning blend, no joint deformation.
  std::vector<Eigen::Vector3d> probe;
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j)
      for (int k = -1; k <= 1; ++k)
        if (i || j || k) probe.push_back(Eigen::Vector3d(i, j, k).normalized() * (rm + 0.5));
  probe.push_back(Eigen::Vector3d::Zero());
  auto usable = [&](const Eigen::Vector3d& c, int s) {
    for (const auto& d : probe)
      if (!rigidAt(c + d, s)) return false;
    return true;
  };
  for (size_t s = 0; s < segs.size(); ++s) {
    const auto& seg = segs[s];
    // A ray start inside the segment (segment frame) and the angle around x from dorsal.
    struct Spot {
      Eigen::Vector3d start;
      double angle_deg;
    };
    std::vector<Spot> wanted, candidates;
    if (seg.shape == ShapeType::kCone) {
      const double axis = (seg.to - seg.reference.translation()).norm();
      const double end = seg.is_tip ? axis + 0.3 * seg.r1 : axis;
      auto at = [&](double f) { return Eigen::Vector3d(f * end, 0, 0); };
      wanted = {{at(0.3), 0.0}, {at(0.8), 0.0}, {at(0.45), 70.0}, {at(0.6), -70.0}};
      for (double a = 0; a <= end; a += 0.5)
        for (double ang = -120; ang <= 120; ang += 10)
          candidates.push_back({{a, 0, 0}, ang});
    } else if (seg.shape == ShapeType::kBox) {
      auto at = [&](double fx, double fy) {
        return Eigen::Vector3d(seg.box_min.x() + fx * (seg.box_max.x() - seg.box_min.x()),
                               seg.box_min.y() + fy * (seg.box_max.y() - seg.box_min.y()), 0);
      };
      wanted = {
          {at(0.25, 0.3), 0.0}, {at(0.75, 0.25), 0.0}, {at(0.5, 0.75), 0.0}, {at(0.78, 0.7), 0.0}};
      for (double fx = 0.05; fx <= 0.95; fx += 0.025)
        for (double fy = 0.05; fy <= 0.95; fy += 0.05)
          candidates.push_back({at(fx, fy), 0.0});
    } else {
      wanted = {{{-18, 0, 0}, 0.0}, {{-42, 0, 0}, 0.0}, {{-28, 0, 0}, 60.0}, {{-35, 0, 0}, -60.0}};
      for (double x = seg.x0; x <= seg.x1; x += 1)
        for (double ang = -90; ang <= 90; ang += 10)
          candidates.push_back({{x, 0, 0}, ang});
    }
    auto surface = [&](const Spot& p) {
      const double ang = p.angle_deg * M_PI / 180.0;
      const Eigen::Vector3d dir =
          seg.reference.linear() * Eigen::Vector3d(0, std::sin(ang), std::cos(ang));
      return toSkin(seg.reference * p.start, dir);
    };
    std::vector<Eigen::Vector3d> good;
    for (const auto& c : candidates) {
      const Eigen::Vector3d p = surface(c);
      if (usable(p, static_cast<int>(s))) good.push_back(p);
    }
    for (size_t k = 0; k < wanted.size(); ++k) {
      const Eigen::Vector3d want = surface(wanted[k]);
      // The usable spot nearest the wanted one, keeping the segment's markers apart.
      double best = 1e18;
      Eigen::Vector3d chosen = want;
      for (const auto& p : good) {
        bool apart = true;
        for (int other : segment_markers_[s])
          apart = apart && (markers_[other].reference_position - p).norm() > 2 * rm + 3;
        const double d = (p - want).squaredNorm();
        if (apart && d < best) best = d, chosen = p;
      }
      if (best == 1e18)
        spdlog::warn("sim: no rigid skin for marker {} of segment {}", k + 1, seg.name);
      SimMarker m;
      m.segment = static_cast<int>(s);
      m.name = seg.name + "_" + std::to_string(k + 1);
      m.reference_normal = hand_.fieldGradient(chosen).normalized();
      m.reference_position = chosen + options_.marker_lift * m.reference_normal;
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
  const float limit = static_cast<float>(options_.deformation_limit_mm);
  out.deform_mm.assign(nv, 0.f);
  out.nonrigid_mm.resize(nv);
  for (const auto& term : joint_terms_) {
    const auto& child = segs[term.joint];
    const double f = std::clamp(pose.angles[term.joint][0] / child.flex_max, 0.0, 1.0);
    out.deform_mm[term.vertex] +=
        static_cast<float>(f * term.bulge_mm * options_.deformation_scale);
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
    d = std::clamp(d, -limit, limit);
    p += d * n.normalized();
    out.mesh.vertices[v] = p;
    out.nonrigid_mm[v] = (p - motion[vertex_segment_[v]] * x).norm();
  });
  out.normals = vertexNormals(out.mesh);
  return out;
}

std::vector<MarkerDisk> SkinModel::markerDisks(const HandPose& pose) const {
  std::vector<MarkerDisk> disks;
  for (const auto& m : markers_) {
    const Eigen::Isometry3d motion =
        pose.world_from_segment[m.segment] * hand_.segments()[m.segment].reference.inverse();
    disks.push_back({(motion * m.reference_position).cast<float>(),
                     (motion.linear() * m.reference_normal).cast<float>(),
                     static_cast<float>(options_.marker_radius)});
  }
  return disks;
}

HandModel SkinModel::handModel() const {
  std::vector<SegmentSpec> specs;
  for (const auto& s : hand_.segments())
    specs.push_back({s.name, s.parent, {}, true, s.reference});
  for (const auto& m : markers_)
    specs[m.segment].markers.push_back({m.name, m.local_position});
  return HandModel(std::move(specs));
}

}  // namespace handscan::sim
