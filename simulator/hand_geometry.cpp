#include "simulator/hand_geometry.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/rigid.h"

#ifndef HANDSCAN_DATA_DIR
#define HANDSCAN_DATA_DIR "simulator/data"
#endif

namespace handscan::sim {
namespace {

double smin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

// Inigo Quilez's exact round-cone distance (segment a→b, radii r1 at a, r2 at b).
double roundCone(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                 double r1, double r2) {
  const Eigen::Vector3d ba = b - a;
  const double l2 = ba.squaredNorm();
  const double rr = r1 - r2;
  const double a2 = l2 - rr * rr;
  const double il2 = 1.0 / l2;
  const Eigen::Vector3d pa = p - a;
  const double y = pa.dot(ba);
  const double z = y - l2;
  const double x2 = (pa * l2 - ba * y).squaredNorm();
  const double y2 = y * y * l2;
  const double z2 = z * z * l2;
  const double k = std::copysign(1.0, rr) * rr * rr * x2;
  if (std::copysign(1.0, z) * a2 * z2 > k) return std::sqrt(x2 + z2) * il2 - r2;
  if (std::copysign(1.0, y) * a2 * y2 < k) return std::sqrt(x2 + y2) * il2 - r1;
  return (std::sqrt(x2 * a2 * il2) + y * rr) * il2 - r1;
}

double roundBox(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                double r) {
  const Eigen::Vector3d c = 0.5 * (lo + hi);
  const Eigen::Vector3d h = 0.5 * (hi - lo) - Eigen::Vector3d::Constant(r);
  const Eigen::Vector3d q = (p - c).cwiseAbs() - h;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - r;
}

Eigen::Vector3d vec3(const YAML::Node& n, const std::string& field) {
  if (!n || !n.IsSequence() || n.size() != 3)
    throw std::runtime_error("hand geometry: " + field + ": expected [x, y, z]");
  return {n[0].as<double>(), n[1].as<double>(), n[2].as<double>()};
}

Eigen::Isometry3d frameFrom(const Eigen::Vector3d& origin, const Eigen::Vector3d& x_axis,
                            const Eigen::Vector3d& dorsal) {
  const Eigen::Vector3d x = x_axis.normalized();
  const Eigen::Vector3d z = (dorsal - dorsal.dot(x) * x).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = origin;
  return T;
}

}  // namespace

std::filesystem::path HandGeometry::defaultPath() {
  return std::filesystem::path(HANDSCAN_DATA_DIR) / "hand-geometry.yaml";
}

HandGeometry HandGeometry::load(const std::filesystem::path& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path.string());
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(path.string() + ": " + e.what());
  }
  HandGeometry g;
  const YAML::Node segs = root["segments"];
  if (!segs || !segs.IsSequence()) throw std::runtime_error(path.string() + ": segments missing");
  for (size_t i = 0; i < segs.size(); ++i) {
    const YAML::Node s = segs[i];
    const std::string field = "segments[" + std::to_string(i) + "]";
    SegmentGeometry seg;
    seg.name = s["name"].as<std::string>();
    if (s["parent"] && !s["parent"].IsNull()) {
      seg.parent = g.segmentIndex(s["parent"].as<std::string>());
      if (seg.parent < 0)
        throw std::runtime_error(path.string() + ": " + field + ".parent unknown");
    }
    const YAML::Node shape = s["shape"];
    const std::string type = shape["type"].as<std::string>();
    const Eigen::Vector3d dorsal = vec3(s["dorsal"], field + ".dorsal");
    seg.flex_max = s["flex_max"].as<double>(0) * kDeg;
    seg.abd_max = s["abd_max"].as<double>(0) * kDeg;
    seg.bulge = s["bulge"].as<double>(0);
    seg.fold = s["fold"].as<double>(0);
    seg.is_tip = s["tip"].as<bool>(false);
    if (type == "cone") {
      seg.shape = ShapeType::kCone;
      seg.r0 = shape["r0"].as<double>();
      seg.r1 = shape["r1"].as<double>();
      Eigen::Vector3d origin, to;
      if (s["origin"]) {
        origin = vec3(s["origin"], field + ".origin");
      } else {
        if (seg.parent < 0 || g.segments_[seg.parent].shape != ShapeType::kCone)
          throw std::runtime_error(path.string() + ": " + field + ": origin needed");
        origin = g.segments_[seg.parent].to;
      }
      if (s["to"]) {
        to = vec3(s["to"], field + ".to");
      } else {
        Eigen::Vector3d dir;
        if (s["angle"]) {
          const double a = s["angle"].as<double>() * kDeg;
          dir = Eigen::Vector3d(std::cos(a), std::sin(a), 0);
        } else {
          dir = g.segments_[seg.parent].reference.linear().col(0);
        }
        const double len = s["length"].as<double>() - (seg.is_tip ? seg.r1 : 0.0);
        to = origin + len * dir;
      }
      seg.to = to;
      seg.reference = frameFrom(origin, to - origin, dorsal);
      seg.length = (to - origin).norm() + (seg.is_tip ? seg.r1 : 0.0);
      seg.half_thickness = seg.r0;
    } else if (type == "box" || type == "cylinder") {
      const Eigen::Vector3d origin = vec3(s["origin"], field + ".origin");
      seg.reference = frameFrom(origin, vec3(s["x"], field + ".x"), dorsal);
      seg.rounding = shape["rounding"].as<double>();
      if (type == "box") {
        seg.shape = ShapeType::kBox;
        seg.box_min = vec3(shape["min"], field + ".shape.min");
        seg.box_max = vec3(shape["max"], field + ".shape.max");
        seg.length = seg.box_max.x();
        seg.half_thickness = 0.5 * (seg.box_max.z() - seg.box_min.z());
      } else {
        seg.shape = ShapeType::kCylinder;
        seg.x0 = shape["x0"].as<double>();
        seg.x1 = shape["x1"].as<double>();
        seg.ry = shape["ry"].as<double>();
        seg.rz = shape["rz"].as<double>();
        seg.length = -seg.x0;
        seg.half_thickness = seg.rz;
      }
    } else {
      throw std::runtime_error(path.string() + ": " + field + ".shape.type: unknown '" + type +
                               "'");
    }
    g.segments_.push_back(seg);
  }
  // The deformation support: a quarter of the shorter of the two bones, 3.5..9 mm.
  for (auto& seg : g.segments_) {
    if (seg.parent < 0) continue;
    const double shorter = std::min(seg.length, g.segments_[seg.parent].length);
    seg.joint_support = std::clamp(0.25 * shorter, 3.5, 9.0);
  }
  g.partners_.resize(g.segments_.size());
  std::vector<bool> blended(g.segments_.size(), false);
  for (const auto& b : root["blends"]) {
    BlendPair p{g.segmentIndex(b["a"].as<std::string>()), g.segmentIndex(b["b"].as<std::string>()),
                b["k"].as<double>()};
    if (p.a < 0 || p.b < 0 || p.k <= 0)
      throw std::runtime_error(path.string() + ": blends: bad pair");
    if (g.segments_[p.a].parent == p.b) std::swap(p.a, p.b);  // a = parent, b = child
    const bool related = g.segments_[p.b].parent == p.a;
    const std::string skin = b["skin"].as<std::string>(related ? "axial" : "distance");
    if (skin != "axial" && skin != "distance")
      throw std::runtime_error(path.string() + ": blends: skin must be axial or distance");
    if (skin == "axial" && !related)
      throw std::runtime_error(path.string() + ": blends: axial skinning needs a parent and child");
    p.axial = skin == "axial";
    g.blends_.push_back(p);
    g.partners_[p.a].push_back(p.b);
    g.partners_[p.b].push_back(p.a);
    blended[p.a] = blended[p.b] = true;
  }
  for (size_t i = 0; i < blended.size(); ++i)
    if (!blended[i]) g.unblended_.push_back(static_cast<int>(i));
  return g;
}

int HandGeometry::segmentIndex(const std::string& name) const {
  for (size_t i = 0; i < segments_.size(); ++i)
    if (segments_[i].name == name) return static_cast<int>(i);
  return -1;
}

const BlendPair* HandGeometry::blend(int a, int b) const {
  for (const auto& p : blends_)
    if ((p.a == a && p.b == b) || (p.a == b && p.b == a)) return &p;
  return nullptr;
}

double HandGeometry::blendRadius(int a, int b) const {
  const BlendPair* p = blend(a, b);
  return p ? p->k : 0;
}

double HandGeometry::primitiveDistance(int i, const Eigen::Vector3d& x) const {
  const SegmentGeometry& s = segments_[i];
  switch (s.shape) {
    case ShapeType::kCone:
      return roundCone(x, s.reference.translation(), s.to, s.r0, s.r1);
    case ShapeType::kBox:
      return roundBox(s.reference.inverse() * x, s.box_min, s.box_max, s.rounding);
    case ShapeType::kCylinder: {
      const Eigen::Vector3d p = s.reference.inverse() * x;
      // Elliptic cross-section, approximately a distance (exact on the axes of the ellipse).
      const double e = std::hypot(p.y() / s.ry, p.z() / s.rz);
      const double cross = (e - 1.0) * std::min(s.ry, s.rz);
      const double along = std::abs(p.x() - 0.5 * (s.x0 + s.x1)) - 0.5 * (s.x1 - s.x0);
      const double r = s.rounding;
      const Eigen::Vector2d q(cross + r, along + r);
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - r;
    }
  }
  return 1e9;
}

double HandGeometry::field(const Eigen::Vector3d& x) const {
  double d = 1e9;
  for (const auto& b : blends_)
    d = std::min(d, smin(primitiveDistance(b.a, x), primitiveDistance(b.b, x), b.k));
  for (int i : unblended_)
    d = std::min(d, primitiveDistance(i, x));
  return d;
}

Eigen::Vector3d HandGeometry::fieldGradient(const Eigen::Vector3d& x) const {
  constexpr double h = 1e-4;
  Eigen::Vector3d g;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[k] = h;
    g[k] = (field(x + e) - field(x - e)) / (2 * h);
  }
  return g;
}

Eigen::AlignedBox3d HandGeometry::bounds(double pad) const {
  Eigen::AlignedBox3d box;
  for (const auto& s : segments_) {
    switch (s.shape) {
      case ShapeType::kCone:
        box.extend(s.reference.translation() - Eigen::Vector3d::Constant(s.r0));
        box.extend(s.reference.translation() + Eigen::Vector3d::Constant(s.r0));
        box.extend(s.to - Eigen::Vector3d::Constant(s.r1));
        box.extend(s.to + Eigen::Vector3d::Constant(s.r1));
        break;
      case ShapeType::kBox:
        for (int c = 0; c < 8; ++c) {
          Eigen::Vector3d p((c & 1) ? s.box_max.x() : s.box_min.x(),
                            (c & 2) ? s.box_max.y() : s.box_min.y(),
                            (c & 4) ? s.box_max.z() : s.box_min.z());
          box.extend(s.reference * p);
        }
        break;
      case ShapeType::kCylinder:
        for (int c = 0; c < 8; ++c) {
          Eigen::Vector3d p((c & 1) ? s.x1 : s.x0, (c & 2) ? s.ry : -s.ry, (c & 4) ? s.rz : -s.rz);
          box.extend(s.reference * p);
        }
        break;
    }
  }
  box.min() -= Eigen::Vector3d::Constant(pad);
  box.max() += Eigen::Vector3d::Constant(pad);
  return box;
}

}  // namespace handscan::sim
