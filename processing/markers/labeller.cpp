#include "processing/markers/labeller.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "processing/markers/rigid_fit.h"

namespace handscan {

Labeller::Labeller(HandModel model, LabelOptions options)
    : model_(std::move(model)), options_(options) {
  const auto& segs = model_.segments();
  parent_from_child_.assign(segs.size(), Eigen::Isometry3d::Identity());
  for (size_t s = 0; s < segs.size(); ++s) {
    if (!segs[s].has_reference)
      throw HandModelError("hand model: segments[" + std::to_string(s) + "].reference (" +
                           segs[s].name +
                           "): missing; labelling needs the reference pose (clips from "
                           "'handscan sim generate' have it)");
    if (segs[s].parent >= 0)
      parent_from_child_[s] =
          segs[static_cast<size_t>(segs[s].parent)].reference.inverse() * segs[s].reference;
  }
}

std::vector<Eigen::Vector3d> Labeller::predictedMarkers() const {
  std::vector<Eigen::Vector3d> out;
  if (!have_previous_) return out;
  const auto& segs = model_.segments();
  for (size_t s = 0; s < segs.size(); ++s)
    if (previous_[s].valid)
      for (const auto& m : segs[s].markers)
        out.push_back(previous_[s].world_from_segment * m.position);
  return out;
}

Eigen::Isometry3d Labeller::firstFrameLayout(const std::vector<Eigen::Vector3d>& obs) const {
  // The reference layout moved onto the observed markers: centroids first, then ICP with a
  // shrinking gate. The result maps the reference pose's world onto this frame's.
  std::vector<Eigen::Vector3d> ref;
  for (const auto& s : model_.segments())
    for (const auto& m : s.markers)
      ref.push_back(s.reference * m.position);
  Eigen::Isometry3d G = Eigen::Isometry3d::Identity();
  if (obs.empty() || ref.empty()) return G;
  Eigen::Vector3d co = Eigen::Vector3d::Zero(), cr = Eigen::Vector3d::Zero();
  for (const auto& p : obs)
    co += p;
  for (const auto& p : ref)
    cr += p;
  G.translation() = co / static_cast<double>(obs.size()) - cr / static_cast<double>(ref.size());
  for (double gate : {options_.first_gate_mm, options_.first_gate_mm / 2, 10.0, 5.0, 5.0}) {
    std::vector<Eigen::Vector3d> from, to;
    for (const auto& r : ref) {
      const Eigen::Vector3d p = G * r;
      double best = gate * gate;
      int bi = -1;
      for (size_t i = 0; i < obs.size(); ++i) {
        const double d2 = (obs[i] - p).squaredNorm();
        if (d2 < best) best = d2, bi = static_cast<int>(i);
      }
      if (bi >= 0) {
        from.push_back(r);
        to.push_back(obs[static_cast<size_t>(bi)]);
      }
    }
    const RigidFit f = fitRigid(from, to);
    if (f.valid) G = f.transform;
  }
  return G;
}

bool Labeller::fitPredicted(int s, const Eigen::Isometry3d& guess,
                            const std::vector<Eigen::Vector3d>& obs, std::vector<char>& used,
                            Labelling& out) {
  const auto& markers = model_.segments()[static_cast<size_t>(s)].markers;
  Eigen::Isometry3d T = guess;
  std::vector<int> pick(markers.size(), -1);
  for (int round = 0; round < 3; ++round) {
    // Each model marker takes its nearest free observation within the gate, closest first.
    std::vector<std::tuple<double, int, int>> pairs;
    for (size_t k = 0; k < markers.size(); ++k) {
      const Eigen::Vector3d p = T * markers[k].position;
      for (size_t i = 0; i < obs.size(); ++i) {
        if (used[i]) continue;
        const double d2 = (obs[i] - p).squaredNorm();
        if (d2 < options_.gate_mm * options_.gate_mm)
          pairs.emplace_back(d2, static_cast<int>(k), static_cast<int>(i));
      }
    }
    std::sort(pairs.begin(), pairs.end());
    std::fill(pick.begin(), pick.end(), -1);
    std::vector<char> taken(obs.size(), 0);
    for (const auto& [d2, k, i] : pairs)
      if (pick[static_cast<size_t>(k)] < 0 && !taken[static_cast<size_t>(i)])
        pick[static_cast<size_t>(k)] = i, taken[static_cast<size_t>(i)] = 1;
    std::vector<Eigen::Vector3d> from, to;
    for (size_t k = 0; k < markers.size(); ++k)
      if (pick[k] >= 0) {
        from.push_back(markers[k].position);
        to.push_back(obs[static_cast<size_t>(pick[k])]);
      }
    const RigidFit f = fitRigid(from, to);
    if (!f.valid) break;
    T = f.transform;
  }
  // A point that the others' fit does not explain (a neighbouring finger's marker inside the
  // gate) is dropped, one at a time, while 3 remain.
  RigidFit f;
  int n = 0;
  for (;;) {
    n = 0;
    std::vector<Eigen::Vector3d> from, to;
    for (size_t k = 0; k < markers.size(); ++k)
      if (pick[k] >= 0) {
        ++n;
        from.push_back(markers[k].position);
        to.push_back(obs[static_cast<size_t>(pick[k])]);
      }
    f = fitRigid(from, to);
    if (!f.valid || n <= 3) break;
    double worst = 0;
    size_t worst_k = 0;
    for (size_t k = 0; k < markers.size(); ++k)
      if (pick[k] >= 0) {
        const double e =
            (f.transform * markers[k].position - obs[static_cast<size_t>(pick[k])]).norm();
        if (e > worst) worst = e, worst_k = k;
      }
    if (worst < options_.marker_tolerance_mm) break;
    pick[worst_k] = -1;
  }
  if (f.valid) {
    // With 3 left, every one must be explained too.
    for (size_t k = 0; k < markers.size(); ++k)
      if (pick[k] >= 0 &&
          (f.transform * markers[k].position - obs[static_cast<size_t>(pick[k])]).norm() >
              options_.marker_tolerance_mm)
        f.valid = false;
  }
  if (!f.valid || f.rms_mm > options_.max_rms_mm) return false;
  for (size_t k = 0; k < markers.size(); ++k)
    if (pick[k] >= 0) {
      used[static_cast<size_t>(pick[k])] = 1;
      out.segment[static_cast<size_t>(pick[k])] = s;
      out.marker[static_cast<size_t>(pick[k])] = static_cast<int>(k);
    }
  SegmentMotion& sm = out.segments[static_cast<size_t>(s)];
  sm.markers = n;
  sm.world_from_segment = f.transform;
  sm.rms_mm = f.rms_mm;
  sm.valid = true;
  return true;
}

bool Labeller::searchAroundJoint(int s, const Eigen::Vector3d& joint,
                                 const std::vector<Eigen::Vector3d>& obs, std::vector<char>& used,
                                 Labelling& out) {
  const auto& markers = model_.segments()[static_cast<size_t>(s)].markers;
  const size_t n = markers.size();
  std::vector<std::vector<int>> cand(n);
  for (size_t k = 0; k < n; ++k) {
    const double r = markers[k].position.norm();
    for (size_t i = 0; i < obs.size(); ++i)
      if (!used[i] && std::abs((obs[i] - joint).norm() - r) < options_.radial_tolerance_mm)
        cand[k].push_back(static_cast<int>(i));
  }
  // Every assignment (a candidate or nothing per marker, no point twice, ≥ 3 markers): the
  // smallest residual with the joint centre as an extra correspondence.
  std::vector<int> pick(n, -1), best;
  double best_rms = options_.max_rms_mm;
  size_t best_count = 0;
  Eigen::Isometry3d best_T;
  std::vector<char> taken(obs.size(), 0);
  std::function<void(size_t)> recurse = [&](size_t k) {
    if (k == n) {
      std::vector<Eigen::Vector3d> from = {Eigen::Vector3d::Zero()}, to = {joint};
      for (size_t j = 0; j < n; ++j)
        if (pick[j] >= 0) {
          from.push_back(markers[j].position);
          to.push_back(obs[static_cast<size_t>(pick[j])]);
        }
      if (from.size() < 4) return;
      const RigidFit f = fitRigid(from, to);
      // More markers win; among as many, the smaller residual.
      const size_t count = from.size();
      if (f.valid && f.rms_mm <= options_.max_rms_mm &&
          (count > best_count || (count == best_count && f.rms_mm < best_rms))) {
        best = pick;
        best_count = count;
        best_rms = f.rms_mm;
        best_T = f.transform;
      }
      return;
    }
    recurse(k + 1);  // this marker unseen
    for (int i : cand[k]) {
      if (taken[static_cast<size_t>(i)]) continue;
      taken[static_cast<size_t>(i)] = 1;
      pick[k] = i;
      recurse(k + 1);
      pick[k] = -1;
      taken[static_cast<size_t>(i)] = 0;
    }
  };
  recurse(0);
  if (best.empty()) return false;
  // Refit on the markers alone (the joint centre only chose the assignment), then let the
  // gate pick up what the radial test missed.
  return fitPredicted(s, best_T, obs, used, out);
}

bool Labeller::searchRigid(int s, const std::vector<Eigen::Vector3d>& obs, std::vector<char>& used,
                           Labelling& out) {
  // The segment's markers as a rigid body: three free points whose mutual distances match three
  // of its markers' give a candidate pose; the gate then adds the rest. Most markers, then the
  // smallest residual, win.
  const auto& markers = model_.segments()[static_cast<size_t>(s)].markers;
  const size_t n = markers.size(), m = obs.size();
  if (n < 3) return false;
  const double tol = options_.radial_tolerance_mm;
  std::vector<double> d(m * m);
  for (size_t i = 0; i < m; ++i)
    for (size_t j = 0; j < m; ++j)
      d[i * m + j] = (obs[i] - obs[j]).norm();
  Labelling best_out;
  int best_n = 0;
  double best_rms = 1e18;
  std::vector<char> best_used;
  for (size_t a = 0; a < n; ++a)
    for (size_t b = a + 1; b < n; ++b)
      for (size_t c = b + 1; c < n; ++c) {
        const double dab = (markers[a].position - markers[b].position).norm();
        const double dac = (markers[a].position - markers[c].position).norm();
        const double dbc = (markers[b].position - markers[c].position).norm();
        for (size_t i = 0; i < m; ++i) {
          if (used[i]) continue;
          for (size_t j = 0; j < m; ++j) {
            if (used[j] || j == i || std::abs(d[i * m + j] - dab) > tol) continue;
            for (size_t k = 0; k < m; ++k) {
              if (used[k] || k == i || k == j || std::abs(d[i * m + k] - dac) > tol ||
                  std::abs(d[j * m + k] - dbc) > tol)
                continue;
              const RigidFit f =
                  fitRigid({markers[a].position, markers[b].position, markers[c].position},
                           {obs[i], obs[j], obs[k]});
              if (!f.valid || f.rms_mm > options_.max_rms_mm) continue;
              Labelling trial = out;
              std::vector<char> trial_used = used;
              if (!fitPredicted(s, f.transform, obs, trial_used, trial)) continue;
              const SegmentMotion& sm = trial.segments[static_cast<size_t>(s)];
              if (sm.markers > best_n || (sm.markers == best_n && sm.rms_mm < best_rms)) {
                best_n = sm.markers;
                best_rms = sm.rms_mm;
                best_out = std::move(trial);
                best_used = std::move(trial_used);
              }
            }
          }
        }
      }
  if (best_n == 0) return false;
  out = std::move(best_out);
  used = std::move(best_used);
  return true;
}

Labelling Labeller::label(const std::vector<Marker3D>& markers) {
  const auto& segs = model_.segments();
  Labelling out;
  out.segment.assign(markers.size(), -1);
  out.marker.assign(markers.size(), -1);
  out.segments.assign(segs.size(), {});
  std::vector<Eigen::Vector3d> obs;
  for (const auto& m : markers)
    obs.push_back(m.position);
  std::vector<char> used(obs.size(), 0);
  const bool first = !have_previous_;
  const Eigen::Isometry3d layout = first ? firstFrameLayout(obs) : Eigen::Isometry3d::Identity();
  for (size_t s = 0; s < segs.size(); ++s) {
    const int parent = segs[s].parent;
    const SegmentMotion* P = parent >= 0 ? &out.segments[static_cast<size_t>(parent)] : nullptr;
    std::vector<Eigen::Isometry3d> guesses;
    if (!first && previous_[s].valid) {
      // Carried along by the parent's motion since the last frame, and as it was.
      if (P && P->valid && previous_[static_cast<size_t>(parent)].valid)
        guesses.push_back(P->world_from_segment *
                          previous_[static_cast<size_t>(parent)].world_from_segment.inverse() *
                          previous_[s].world_from_segment);
      guesses.push_back(previous_[s].world_from_segment);
    }
    if (P && P->valid) guesses.push_back(P->world_from_segment * parent_from_child_[s]);
    if (first) guesses.push_back(layout * segs[s].reference);
    bool done = false;
    for (const auto& g : guesses)
      if ((done = fitPredicted(static_cast<int>(s), g, obs, used, out))) break;
    if (!done && P && P->valid)
      done = searchAroundJoint(static_cast<int>(s),
                               P->world_from_segment * parent_from_child_[s].translation(), obs,
                               used, out);
    if (!done && !(P && P->valid)) done = searchRigid(static_cast<int>(s), obs, used, out);
    // Otherwise its markers stay unlabelled: one or two points near a guess are not forced.
  }
  // Segments lost this frame keep their last motion to seed the next one.
  if (first) previous_.assign(segs.size(), {});
  for (size_t s = 0; s < segs.size(); ++s)
    if (out.segments[s].valid) previous_[s] = out.segments[s];
  have_previous_ = true;
  return out;
}

}  // namespace handscan
