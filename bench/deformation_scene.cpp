#include "bench/deformation_scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

#include "core/npy.h"

namespace handscan::bench {

namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

double spow(double x, double e) {
  return std::copysign(std::pow(std::abs(x), e), x);
}

// A surface part: (u, v) ∈ [0, 1] × [0, 1) → mm, v around (periodic), u along; a row at u = 0
// or u = 1 may collapse to a point (a pole).
class Part {
 public:
  virtual ~Part() = default;
  virtual Vec3 at(double u, double v) const = 0;
  virtual Vec3 outwardHint(double u, double v) const = 0;  // any vector on the outer side
  virtual bool inside(const Vec3& x) const = 0;
  virtual bool poleAtStart() const = 0;
  // Signed displacement (mm, along the outward normal) of the shape relative to the observed
  // surface at (u, v): the non-rigid deformation the stage measures.
  virtual double deformation(double u, double v) const = 0;
  int rows = 0, cols = 0;

  Vec3 normal(double u, double v) const {
    const double h = 1e-4;
    Vec3 n = (at(std::min(u + h, 1.0), v) - at(std::max(u - h, 0.0), v))
                 .cross(at(u, v + h) - at(u, v - h));
    const Vec3 hint = outwardHint(u, v);
    if (n.squaredNorm() < 1e-20) return hint.normalized();
    n.normalize();
    return n.dot(hint) < 0 ? -n : n;
  }
};

// The palm: a convex superquadric slab centred at the origin, thickness along y (back of the
// hand +y), fingers towards +z.
class Palm : public Part {
 public:
  static constexpr double kA = 42, kB = 13, kC = 48, kE1 = 0.7, kE2 = 0.6;
  explicit Palm(double wave_phase, double edge_mm) : phase_(wave_phase) {
    rows = static_cast<int>(std::ceil(80 / edge_mm));
    cols = static_cast<int>(std::ceil(330 / edge_mm));
  }
  Vec3 at(double u, double v) const override {
    const double eta = -kPi / 2 + u * kPi, omega = 2 * kPi * v - kPi;
    const double ce = spow(std::cos(eta), kE1);
    return {kA * ce * spow(std::cos(omega), kE2), kB * spow(std::sin(eta), kE1),
            kC * ce * spow(std::sin(omega), kE2)};
  }
  Vec3 outwardHint(double u, double v) const override {
    const Vec3 p = at(u, v);
    return {p.x() / (kA * kA), p.y() / (kB * kB), p.z() / (kC * kC)};
  }
  bool inside(const Vec3& x) const override {
    const double xz =
        std::pow(std::abs(x.x() / kA), 2 / kE2) + std::pow(std::abs(x.z() / kC), 2 / kE2);
    return std::pow(xz, kE2 / kE1) + std::pow(std::abs(x.y() / kB), 2 / kE1) < 1;
  }
  bool poleAtStart() const override { return true; }
  double deformation(double u, double v) const override {
    const Vec3 p = at(u, v);
    return 0.8 * std::sin(0.11 * p.x() + phase_) * std::cos(0.07 * p.z());
  }

 private:
  double phase_;
};

// A finger: a tube bent at constant curvature by `flexion` towards `bend`, tapering from r0 to
// r1, capped by a half sphere; its base lies inside the palm.
class Finger : public Part {
 public:
  Finger(const Vec3& base, const Vec3& direction, const Vec3& bend, double r0, double r1,
         double length, double flexion_rad, double edge_mm)
      : b_(base), d_(direction.normalized()), r0_(r0), r1_(r1), l_(length), flexion_(flexion_rad) {
    m_ = (bend - bend.dot(d_) * d_).normalized();
    a_ = d_.cross(m_);
    k_ = flexion_ / l_;
    rows = static_cast<int>(std::ceil((l_ + r1_) / edge_mm));
    cols = static_cast<int>(std::ceil(2 * kPi * r0_ / edge_mm));
    mid_ = centre(l_ / 2);
    for (double s = 0; s <= l_; s += 0.5)  // balls along the axis, for inside()
      axis_.emplace_back(centre(s), radius(s));
  }
  double sAt(double u) const { return u * (l_ + r1_); }
  Vec3 centre(double s) const {
    if (s > l_) return centre(l_) + tangent(l_) * (s - l_);
    if (std::abs(k_) < 1e-9) return b_ + s * d_;
    return b_ + std::sin(k_ * s) / k_ * d_ + (1 - std::cos(k_ * s)) / k_ * m_;
  }
  Vec3 tangent(double s) const {
    s = std::min(s, l_);
    return std::cos(k_ * s) * d_ + std::sin(k_ * s) * m_;
  }
  Vec3 across(double s) const {  // the bending side's direction, normal to the tangent
    s = std::min(s, l_);
    return -std::sin(k_ * s) * d_ + std::cos(k_ * s) * m_;
  }
  double radius(double s) const {
    if (s <= l_) return r0_ + (r1_ - r0_) * s / l_;
    return std::sqrt(std::max(0.0, r1_ * r1_ - (s - l_) * (s - l_)));
  }
  Vec3 at(double u, double v) const override {
    const double s = sAt(u), t = 2 * kPi * v;
    return centre(s) + radius(s) * (std::cos(t) * a_ + std::sin(t) * across(s));
  }
  Vec3 outwardHint(double u, double v) const override {
    const double s = sAt(u);
    if (s > l_ + r1_ - 1e-6) return tangent(l_);
    return at(u, v) - centre(std::min(s, l_));
  }
  bool inside(const Vec3& x) const override {
    if ((x - mid_).norm() > l_ / 2 + r1_ + r0_ + 1) return false;
    for (const auto& [c, r] : axis_)
      if ((x - c).squaredNorm() < r * r) return true;
    // The cap: the half ball beyond the tip.
    return (x - centre(l_)).norm() < r1_ && (x - centre(l_)).dot(tangent(l_)) > 0;
  }
  bool poleAtStart() const override { return false; }
  double deformation(double u, double v) const override {
    // Bulges on the back of the joints, creases on the bending side, growing with flexion.
    const double s = sAt(u), t = 2 * kPi * v;
    const double joints =
        std::exp(-std::pow((s - 0.45 * l_) / 6, 2)) + std::exp(-std::pow((s - 0.75 * l_) / 6, 2));
    return 3.0 * (flexion_ / 1.9) * joints * (0.3 - 0.7 * std::sin(t));
  }

 private:
  Vec3 b_, d_, m_, a_, mid_;
  double r0_, r1_, l_, flexion_, k_;
  std::vector<std::pair<Vec3, double>> axis_;
};

struct Hand {
  std::vector<std::unique_ptr<Part>> parts;  // the palm first
  Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
};

Hand handInPose(int pose, double edge_mm) {
  Hand h;
  const double p = pose;
  h.parts.push_back(std::make_unique<Palm>(0.4 * p, edge_mm));
  const double xs[4] = {-27, -9, 9, 27}, lengths[4] = {62, 74, 78, 70};
  for (int f = 0; f < 4; ++f) {
    const double flexion = (15 + 45 * (1 + std::sin(2 * kPi * p / 37 + 1.3 * f))) * kPi / 180;
    h.parts.push_back(std::make_unique<Finger>(Vec3(xs[f], 0, 36), Vec3(0.04 * xs[f] / 27, 0, 1),
                                               Vec3(0, -1, 0), 8.5, 7.0, lengths[f], flexion,
                                               edge_mm));
  }
  const double thumb = (10 + 25 * (1 + std::sin(2 * kPi * p / 23))) * kPi / 180;
  h.parts.push_back(std::make_unique<Finger>(Vec3(-32, -3, 0), Vec3(-0.8, -0.2, 0.55),
                                             Vec3(0.6, -0.8, 0), 10, 8, 60, thumb, edge_mm));
  const Vec3 axis = Vec3(std::sin(0.7 * p), std::cos(1.1 * p), 0.5).normalized();
  h.motion = Eigen::Translation3d(15 * std::sin(0.23 * p), 8 * std::cos(0.19 * p),
                                  10 * std::sin(0.13 * p)) *
             Eigen::AngleAxisd(12 * kPi / 180 * std::sin(0.31 * p), axis);
  return h;
}

bool insideAnother(const Hand& h, size_t self, const Vec3& x) {
  for (size_t k = 0; k < h.parts.size(); ++k)
    if (k != self && h.parts[k]->inside(x)) return true;
  return false;
}

// Indices `n` evenly spread over [0, total).
std::vector<size_t> evenly(size_t total, size_t n) {
  std::vector<size_t> idx(n);
  for (size_t t = 0; t < n; ++t)
    idx[t] = t * total / n;
  return idx;
}

// `count` points of part k on a jittered grid in (u, v) order, kept where `accept` says,
// evenly subsampled to exactly `count`.
template <class Accept, class Place>
void sampleOnPart(const Part& part, size_t count, double u0, double u1, std::mt19937_64& rng,
                  Accept&& accept, Place&& place, std::vector<Eigen::Vector3f>* out) {
  std::uniform_real_distribution<double> jitter(0, 1);
  for (double factor = 1.6;; factor *= 1.5) {
    const double aspect = static_cast<double>(part.cols) / part.rows;
    const auto rows = static_cast<size_t>(std::ceil(std::sqrt(factor * count / aspect))) + 1;
    const auto cols = static_cast<size_t>(std::ceil(factor * count / rows)) + 1;
    std::vector<Vec3> kept;
    for (size_t i = 0; i < rows; ++i)
      for (size_t j = 0; j < cols; ++j) {
        const double u = u0 + (u1 - u0) * (i + jitter(rng)) / rows, v = (j + jitter(rng)) / cols;
        Vec3 q;
        if (accept(u, v, &q)) kept.push_back(place(u, v, q));
      }
    if (kept.size() < count) continue;
    for (size_t i : evenly(kept.size(), count))
      out->push_back(kept[i].cast<float>());
    return;
  }
}

}  // namespace

DeformationPose makeDeformationPose(int pose, const DeformationSceneOptions& options) {
  const Hand hand = handInPose(pose, options.edge_mm);
  std::mt19937_64 rng(0x5eedULL + 1000003ULL * static_cast<uint64_t>(pose));
  std::normal_distribution<double> range_noise(0, 0.1), shape_noise(0, 0.3);

  // The observed surface: every part's grid, triangles inside another part removed.
  DeformationPose out;
  std::vector<Vec3> vertices;
  std::vector<Eigen::Vector3i> triangles;
  std::vector<size_t> part_cells(hand.parts.size(), 0);
  for (size_t k = 0; k < hand.parts.size(); ++k) {
    const Part& part = *hand.parts[k];
    const int first = static_cast<int>(vertices.size());
    // Vertex (i, j): the start pole (if any), the rings, the end pole.
    const int ring0 = part.poleAtStart() ? 1 : 0;
    auto id = [&](int i, int j) {
      if (i < ring0) return first;
      return first + ring0 + (i - ring0) * part.cols + (i == part.rows ? 0 : j % part.cols);
    };
    for (int i = 0; i <= part.rows; ++i) {
      const bool pole = (i == 0 && part.poleAtStart()) || i == part.rows;
      for (int j = 0; j < (pole ? 1 : part.cols); ++j) {
        const double u = static_cast<double>(i) / part.rows, v = static_cast<double>(j) / part.cols;
        vertices.push_back(part.at(u, v) + range_noise(rng) * part.normal(u, v));
      }
    }
    // Counter-clockwise seen from outside: (u, v) is right- or left-handed about the normal.
    const Vec3 pu = part.at(0.51, 0.3) - part.at(0.49, 0.3),
               pv = part.at(0.5, 0.31) - part.at(0.5, 0.29);
    const bool flip = pu.cross(pv).dot(part.outwardHint(0.5, 0.3)) < 0;
    for (int i = 0; i < part.rows; ++i)
      for (int j = 0; j < part.cols; ++j) {
        const Vec3 centre = part.at((i + 0.5) / part.rows, (j + 0.5) / part.cols);
        if (insideAnother(hand, k, centre)) continue;
        ++part_cells[k];
        const int q00 = id(i, j), q10 = id(i + 1, j), q11 = id(i + 1, j + 1), q01 = id(i, j + 1);
        const std::array<Eigen::Vector3i, 2> two = {Eigen::Vector3i(q00, q10, q11),
                                                    Eigen::Vector3i(q00, q11, q01)};
        for (Eigen::Vector3i t : two) {
          if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) continue;  // at a pole
          if (flip) std::swap(t[1], t[2]);
          triangles.push_back(t);
        }
      }
  }

  // Holes where the pose hid the skin: discs 3–9 mm in radius, at least 25 mm apart.
  std::vector<std::pair<Vec3, double>> holes;
  std::uniform_int_distribution<size_t> pick(0, triangles.size() - 1);
  std::uniform_real_distribution<double> hole_radius(3, 9);
  for (int tries = 0; static_cast<int>(holes.size()) < options.holes && tries < 1000; ++tries) {
    const Eigen::Vector3i& t = triangles[pick(rng)];
    const Vec3 c = (vertices[t[0]] + vertices[t[1]] + vertices[t[2]]) / 3;
    if (std::none_of(holes.begin(), holes.end(),
                     [&](const auto& h) { return (h.first - c).norm() < 25; }))
      holes.emplace_back(c, hole_radius(rng));
  }
  std::vector<int> remap(vertices.size(), -1);
  for (const auto& t : triangles) {
    const Vec3 c = (vertices[t[0]] + vertices[t[1]] + vertices[t[2]]) / 3;
    if (std::any_of(holes.begin(), holes.end(),
                    [&](const auto& h) { return (h.first - c).norm() < h.second; }))
      continue;
    Eigen::Vector3i kept;
    for (int e = 0; e < 3; ++e) {
      if (remap[t[e]] < 0) {
        remap[t[e]] = static_cast<int>(out.observed.vertices.size());
        out.observed.vertices.push_back((hand.motion * vertices[t[e]]).cast<float>());
      }
      kept[e] = remap[t[e]];
    }
    out.observed.triangles.push_back(kept);
  }

  // The shape points near the surface, per part in proportion to its observed cells.
  const auto far = static_cast<size_t>(std::llround(options.far_fraction * options.points));
  const size_t near = options.points - far;
  size_t all_cells = 0;
  for (size_t c : part_cells)
    all_cells += c;
  size_t placed = 0;
  for (size_t k = 0; k < hand.parts.size(); ++k) {
    const Part& part = *hand.parts[k];
    const size_t count =
        k + 1 == hand.parts.size() ? near - placed : near * part_cells[k] / all_cells;
    placed += count;
    sampleOnPart(
        part, count, 0, 1, rng,
        [&](double u, double v, Vec3* q) {
          *q = part.at(u, v);
          return !insideAnother(hand, k, *q);
        },
        [&](double u, double v, const Vec3& q) {
          const double d = std::clamp(part.deformation(u, v) + shape_noise(rng), -5.0, 5.0);
          return hand.motion * (q + d * part.normal(u, v));
        },
        &out.points);
  }
  out.near_points = out.points.size();

  // The far points: 16.5–40 mm above the middle of the back of the hand.
  const Part& palm = *hand.parts[0];
  std::uniform_real_distribution<double> height(16.5, 40);
  sampleOnPart(
      palm, far, 0.62, 1, rng,
      [&](double u, double v, Vec3* q) {
        *q = palm.at(u, v);
        return std::abs(q->x()) < 25 && q->z() > -38 && q->z() < 5;
      },
      [&](double u, double v, const Vec3& q) {
        return hand.motion * (q + height(rng) * palm.normal(u, v));
      },
      &out.points);
  return out;
}

std::filesystem::path deformationPoseFile(const std::filesystem::path& dir, int index,
                                          const std::string& what) {
  char name[64];
  std::snprintf(name, sizeof name, "pose_%04d_%s.npy", index, what.c_str());
  return dir / name;
}

namespace {
template <class V>
FloatImage threeColumns(const std::vector<V>& rows) {
  FloatImage m;
  m.rows = static_cast<int>(rows.size());
  m.cols = 3;
  m.data.reserve(rows.size() * 3);
  for (const auto& r : rows)
    for (int k = 0; k < 3; ++k)
      m.data.push_back(static_cast<float>(r[k]));
  return m;
}
}  // namespace

void writeDeformationPose(const std::filesystem::path& dir, int index,
                          const DeformationPose& pose) {
  std::filesystem::create_directories(dir);
  writeNpy(deformationPoseFile(dir, index, "vertices"), threeColumns(pose.observed.vertices));
  writeNpy(deformationPoseFile(dir, index, "triangles"), threeColumns(pose.observed.triangles));
  writeNpy(deformationPoseFile(dir, index, "points"), threeColumns(pose.points));
}

std::filesystem::path defaultOpen3dScript() {
  return HANDSCAN_OPEN3D_SCRIPT;
}

Open3dBaseline runOpen3dBaseline(const std::filesystem::path& dir, int poses, int repeats,
                                 float radius_mm, const std::vector<float>& ours_distance,
                                 const std::string& python, const std::filesystem::path& script) {
  Open3dBaseline b;
  if (!std::filesystem::exists(python)) {
    b.error = python + " not found";
    return b;
  }
  if (!std::filesystem::exists(script)) {
    b.error = script.string() + " not found";
    return b;
  }
  if (!ours_distance.empty()) {
    FloatImage d;
    d.rows = static_cast<int>(ours_distance.size());
    d.cols = 1;
    d.data = ours_distance;
    writeNpy(dir / "ours_distance_0000.npy", d);
  }
  auto quote = [](const std::string& s) {
    std::string q = "'";
    for (char c : s)
      q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  };
  const std::string cmd = quote(python) + " " + quote(script.string()) + " --dir " +
                          quote(dir.string()) + " --poses " + std::to_string(poses) +
                          " --repeats " + std::to_string(repeats) + " --radius " +
                          std::to_string(radius_mm) + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) {
    b.error = "cannot run " + cmd;
    return b;
  }
  std::string output, last_json;
  char line[4096];
  while (std::fgets(line, sizeof line, pipe)) {
    output += line;
    if (line[0] == '{') last_json = line;
  }
  const int status = pclose(pipe);
  if (status != 0 || last_json.empty()) {
    b.error = "the Open3D baseline failed (status " + std::to_string(status) +
              "): " + output.substr(output.size() > 600 ? output.size() - 600 : 0);
    return b;
  }
  try {
    const nlohmann::json j = nlohmann::json::parse(last_json);
    b.version = j.at("open3d").get<std::string>();
    b.poses = j.at("poses").get<int>();
    b.threads = j.value("threads", 0);
    b.ms_per_pose = j.at("ms_per_pose").get<double>();
    b.build_ms = j.at("build_ms").get<double>();
    b.value_mismatches = j.value("value_mismatches", size_t{0});
    b.max_difference_mm = j.value("max_difference_mm", 0.0);
    b.ran = true;
  } catch (const std::exception& e) {
    b.error = std::string("the Open3D baseline's output: ") + e.what() + ": " + last_json;
  }
  return b;
}

}  // namespace handscan::bench
