#include "simulator/skin_detail.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace handscan::sim {
namespace {

float hash3(int x, int y, int z) {
  uint32_t h = static_cast<uint32_t>(x) * 73856093u ^ static_cast<uint32_t>(y) * 19349663u ^
               static_cast<uint32_t>(z) * 83492791u;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return static_cast<float>(h & 0xffffff) / static_cast<float>(0xffffff);
}

// The back of the hand and the proximal phalanges carry hair: the wrist, the palm's two
// segments, each finger's proximal phalanx (`?3`) and the thumb's (T2).
bool hairySegment(const std::string& name) {
  return name == "W" || name == "P1" || name == "P2" || name == "T2" ||
         (name.size() == 2 && name[1] == '3' && name != "T3");
}

// A line of Gaussian profile (FWHM `width`) at distance d, averaged over a pixel of `footprint`:
// the Gaussian widened by the pixel's box (σ² + f²/12), its integral kept.
float lineProfile(float d, float width, float footprint) {
  const float s = width / 2.3548f;
  const float se2 = s * s + footprint * footprint / 12.f;
  return std::sqrt(s * s / se2) * std::exp(-0.5f * d * d / se2);
}

constexpr float kCreaseOffsetMm = 0.8f;  // the flexor creases: two lines, ±this from the joint
constexpr float kWrinkleReachMm = 4.f;   // the extensor wrinkles: within this of the joint
constexpr float kHairLift = 1.5f;  // mm: a hair belongs to skin this close to its root's plane
constexpr float kMaxFootprintMm = 0.5f;  // a pixel's footprint on the skin, at most, for the hairs
constexpr float kHairReachMm = kHairLift + kMaxFootprintMm;
constexpr float kHairCellMm = 2.f;

}  // namespace

float valueNoise(const Eigen::Vector3f& p) {
  const Eigen::Vector3f f = p.array().floor();
  const Eigen::Vector3f t = p - f;
  const Eigen::Vector3f s = t.array() * t.array() * (3.f - 2.f * t.array());
  const int x = static_cast<int>(f.x()), y = static_cast<int>(f.y()), z = static_cast<int>(f.z());
  float acc = 0;
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    const float w = (dx ? s.x() : 1 - s.x()) * (dy ? s.y() : 1 - s.y()) * (dz ? s.z() : 1 - s.z());
    acc += w * hash3(x + dx, y + dy, z + dz);
  }
  return acc;
}

SkinDetail::SkinDetail(const SkinModel& skin, const SkinSurface& surface) : surface_(surface) {
  const TriangleMesh& mesh = skin.reference();
  const auto& segs = skin.hand().segments();
  const size_t nt = mesh.triangles.size();
  triangle_segment_.resize(nt);
  palm_.resize(nt);
  hairy_.resize(nt);
  std::vector<Eigen::Vector3f> normal(nt);
  std::vector<float> area(nt);
  for (size_t t = 0; t < nt; ++t) {
    const Eigen::Vector3i& tri = mesh.triangles[t];
    const Eigen::Vector3f a = mesh.vertices[tri[0]], b = mesh.vertices[tri[1]],
                          c = mesh.vertices[tri[2]];
    const Eigen::Vector3f cross = (b - a).cross(c - a);
    area[t] = 0.5f * cross.norm();
    normal[t] = cross.normalized();
    const int s = skin.vertexSegment()[tri[0]];
    triangle_segment_[t] = s;
    const Eigen::Vector3f dorsal = segs[s].reference.linear().col(2).cast<float>();
    const float up = normal[t].dot(dorsal);
    palm_[t] = static_cast<float>(smoothstep(0.1, 0.6, -up));
    hairy_[t] = hairySegment(segs[s].name) && up > 0.25f;
  }
  // Melanin and sebum at the vertices: smooth noise (15 and 9 mm), less melanin and half the
  // sebum on the palm (the vertex's triangles' mean).
  triangles_ = mesh.triangles;
  std::vector<float> vertex_palm(mesh.vertices.size(), 0), count(mesh.vertices.size(), 0);
  for (size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      vertex_palm[mesh.triangles[t][k]] += palm_[t];
      count[mesh.triangles[t][k]] += 1;
    }
  vertex_melanin_.resize(mesh.vertices.size());
  vertex_absorbed_.resize(mesh.vertices.size());
  vertex_sebum_.resize(mesh.vertices.size());
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const float palm = count[i] > 0 ? vertex_palm[i] / count[i] : 0;
    const Eigen::Vector3f& p = mesh.vertices[i];
    const float n = 2 * valueNoise(p / 15.f + Eigen::Vector3f::Constant(41.f)) - 1;
    vertex_melanin_[i] =
        static_cast<float>(surface.melanin) * (n * (1 - 0.5f * palm) - 0.5f * palm);
    for (int c = 0; c < 3; ++c)  // RGB here, the absorption BGR
      vertex_absorbed_[i][c] =
          std::exp(-vertex_melanin_[i] * static_cast<float>(surface.melanin_absorption[2 - c]));
    vertex_sebum_[i] = static_cast<float>(surface.sebum) *
                       (0.6f + 0.4f * valueNoise(p / 9.f + Eigen::Vector3f::Constant(73.f))) *
                       (1 - 0.5f * palm);
  }
  for (size_t c = 0; c < segs.size(); ++c) {
    if (segs[c].parent < 0 || segs[c].flex_max <= 0) continue;
    joints_.push_back({segs[c], segs[c].reference.inverse(), static_cast<int>(c)});
  }
  segment_joints_.resize(segs.size());
  for (size_t k = 0; k < joints_.size(); ++k) {
    segment_joints_[static_cast<size_t>(joints_[k].child)].push_back(static_cast<int>(k));
    segment_joints_[static_cast<size_t>(joints_[k].geometry.parent)].push_back(static_cast<int>(k));
  }

  // The hairs: Poisson roots over the hairy triangles' area, each lying along its segment's
  // bone (±15°), its length uniform in ±40 % of the mean.
  std::mt19937_64 rng(surface.seed * 6151 + 17);
  std::uniform_real_distribution<float> unit(0.f, 1.f);
  std::normal_distribution<float> angle(0.f, static_cast<float>(15 * M_PI / 180));
  const float density = static_cast<float>(surface.hair_per_cm2 / 100.0);  // per mm²
  const float L = static_cast<float>(surface.hair_length_mm);
  for (size_t t = 0; t < nt; ++t) {
    if (!hairy_[t]) continue;
    hairy_area_mm2_ += area[t];
    const int count = std::poisson_distribution<int>(density * area[t])(rng);
    const Eigen::Vector3i& tri = mesh.triangles[t];
    const Eigen::Vector3f along =
        segs[triangle_segment_[t]].reference.linear().col(0).cast<float>();
    for (int k = 0; k < count; ++k) {
      float u = unit(rng), v = unit(rng);
      if (u + v > 1) u = 1 - u, v = 1 - v;
      Hair h;
      h.root = mesh.vertices[tri[0]] + u * (mesh.vertices[tri[1]] - mesh.vertices[tri[0]]) +
               v * (mesh.vertices[tri[2]] - mesh.vertices[tri[0]]);
      h.normal = normal[t];
      Eigen::Vector3f d = along - along.dot(h.normal) * h.normal;
      if (d.squaredNorm() < 1e-6f) d = h.normal.unitOrthogonal();
      h.dir = Eigen::AngleAxisf(angle(rng), h.normal) * d.normalized();
      h.length = L * (0.6f + 0.8f * unit(rng));
      hairs_.push_back(h);
    }
  }
  Eigen::AlignedBox3f box;
  for (const auto& v : mesh.vertices)
    box.extend(v);
  const Eigen::Vector3f reach = Eigen::Vector3f::Constant(kHairReachMm);
  grid_origin_ = box.min() - reach - Eigen::Vector3f::Constant(kHairCellMm);
  grid_size_ = ((box.max() + reach - grid_origin_) / kHairCellMm).array().floor().cast<int>() + 2;
  cells_.resize(static_cast<size_t>(grid_size_.prod()));
  for (size_t i = 0; i < hairs_.size(); ++i) {
    const Hair& h = hairs_[i];
    Eigen::AlignedBox3f bounds(h.root);
    bounds.extend(h.root + h.length * h.dir);
    const Eigen::Vector3i lo = cellOf(bounds.min() - reach), hi = cellOf(bounds.max() + reach);
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int x = lo.x(); x <= hi.x(); ++x)
          cells_[cellIndex({x, y, z})].push_back(static_cast<int>(i));
  }
}

Eigen::Vector3i SkinDetail::cellOf(const Eigen::Vector3f& p) const {
  const Eigen::Vector3i c = ((p - grid_origin_) / kHairCellMm).array().floor().cast<int>();
  return c.cwiseMax(0).cwiseMin(grid_size_ - Eigen::Vector3i::Ones());
}

size_t SkinDetail::cellIndex(const Eigen::Vector3i& c) const {
  return (static_cast<size_t>(c.z()) * grid_size_.y() + c.y()) * grid_size_.x() + c.x();
}

template <class T>
T SkinDetail::interpolate(const std::vector<T>& at_vertices, int tri, float u, float v) const {
  const Eigen::Vector3i& t = triangles_[static_cast<size_t>(tri)];
  return (1 - u - v) * at_vertices[t[0]] + u * at_vertices[t[1]] + v * at_vertices[t[2]];
}

double SkinDetail::meanHairLengthMm() const {
  double sum = 0;
  for (const auto& h : hairs_)
    sum += h.length;
  return hairs_.empty() ? 0 : sum / static_cast<double>(hairs_.size());
}

float SkinDetail::hairCoverage(int tri, const Eigen::Vector3f& p, float footprint_mm) const {
  if (!hairy_[tri] || hairs_.empty() || surface_.hair_width_mm <= 0) return 0;
  const float w = static_cast<float>(surface_.hair_width_mm);
  const float f = std::clamp(footprint_mm, 1e-3f, kMaxFootprintMm);
  float clear = 1;  // the share of the pixel no hair covers
  for (const int i : cells_[cellIndex(cellOf(p))]) {
    const Hair& h = hairs_[i];
    const Eigen::Vector3f v = p - h.root;
    const float lift = v.dot(h.normal);
    if (std::abs(lift) > kHairLift) continue;
    // The distance along the skin (the root's tangent plane) to the hair's segment.
    const Eigen::Vector3f flat = v - lift * h.normal;
    const float t = std::clamp(flat.dot(h.dir), 0.f, h.length);
    const float d = (flat - t * h.dir).norm();
    if (d > 0.5f * (w + f)) continue;
    const float lo = std::max(d - 0.5f * f, -0.5f * w), hi = std::min(d + 0.5f * f, 0.5f * w);
    clear *= 1 - std::clamp((hi - lo) / f, 0.f, 1.f);
  }
  return 1 - clear;
}

float SkinDetail::creaseDarkening(int tri, const Eigen::Vector3f& p, float footprint_mm) const {
  float dark = 0;
  for (const int k : segment_joints_[static_cast<size_t>(triangle_segment_[tri])]) {
    const Joint& j = joints_[static_cast<size_t>(k)];
    const Eigen::Vector3f l = (j.segment_from_world * p.cast<double>()).cast<float>();
    if (std::abs(l.x()) > kWrinkleReachMm + 1) continue;
    // The flexor and extensor sides as the skin's deformation has them.
    const JointSides sides = jointSides(j.geometry, l.cast<double>());
    const auto flexor = static_cast<float>(sides.flexor * sides.lateral);
    const auto extensor = static_cast<float>(sides.extensor * sides.lateral);
    const float width = static_cast<float>(surface_.crease_width_mm);
    if (flexor > 0)
      dark += static_cast<float>(surface_.crease_depth) * flexor *
              (lineProfile(l.x() - kCreaseOffsetMm, width, footprint_mm) +
               lineProfile(l.x() + kCreaseOffsetMm, width, footprint_mm));
    const float spacing = static_cast<float>(surface_.wrinkle_spacing_mm);
    if (extensor > 0 && spacing > 0 && std::abs(l.x()) < kWrinkleReachMm) {
      const float d = l.x() - spacing * std::round(l.x() / spacing);
      dark += static_cast<float>(surface_.wrinkle_depth) * extensor *
              (1 - std::abs(l.x()) / kWrinkleReachMm) * lineProfile(d, 0.6f * width, footprint_mm);
    }
  }
  return std::min(dark, 0.9f);
}

float SkinDetail::melaninDensity(int tri, float u, float v) const {
  return interpolate(vertex_melanin_, tri, u, v);
}

float SkinDetail::sebum(int tri, float u, float v) const {
  return interpolate(vertex_sebum_, tri, u, v);
}

Eigen::Vector3f SkinDetail::albedo(int tri, float u, float v, const Eigen::Vector3f& p,
                                   const Eigen::Vector3f& albedo, float footprint_mm) const {
  Eigen::Vector3f a = albedo.cwiseProduct(interpolate(vertex_absorbed_, tri, u, v));
  a *= 1 - creaseDarkening(tri, p, footprint_mm);
  const float cover =
      static_cast<float>(surface_.hair_opacity) * hairCoverage(tri, p, footprint_mm);
  if (cover == 0) return a;
  const Eigen::Vector3f hair(static_cast<float>(surface_.hair_rgb[0]),
                             static_cast<float>(surface_.hair_rgb[1]),
                             static_cast<float>(surface_.hair_rgb[2]));
  return (1 - cover) * a + cover * hair;
}

}  // namespace handscan::sim
