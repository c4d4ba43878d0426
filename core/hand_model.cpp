#include "core/hand_model.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <set>

namespace handscan {

const std::vector<std::string>& standardSegmentNames() {
  static const std::vector<std::string> names = {"W",  "P1", "P2", "T3", "T2", "T1",
                                                 "I3", "I2", "I1", "M3", "M2", "M1",
                                                 "R3", "R2", "R1", "L3", "L2", "L1"};
  return names;
}

HandModel::HandModel(std::vector<SegmentSpec> segments) : segments_(std::move(segments)) {
  int roots = 0;
  std::set<std::string> seen;
  for (size_t i = 0; i < segments_.size(); ++i) {
    const auto& s = segments_[i];
    if (!seen.insert(s.name).second)
      throw HandModelError("segments[" + std::to_string(i) + "].name: duplicate '" + s.name + "'");
    if (s.parent < 0)
      ++roots;
    else if (s.parent >= static_cast<int>(i))
      throw HandModelError("segments[" + std::to_string(i) + "].parent: segment '" + s.name +
                           "' must come after its parent");
  }
  if (roots != 1)
    throw HandModelError("segments: expected exactly one root, found " + std::to_string(roots));
}

int HandModel::segmentIndex(const std::string& name) const {
  for (size_t i = 0; i < segments_.size(); ++i)
    if (segments_[i].name == name) return static_cast<int>(i);
  return -1;
}

std::vector<int> HandModel::children(int segment) const {
  std::vector<int> out;
  for (size_t i = 0; i < segments_.size(); ++i)
    if (segments_[i].parent == segment) out.push_back(static_cast<int>(i));
  return out;
}

size_t HandModel::markerCount() const {
  size_t n = 0;
  for (const auto& s : segments_)
    n += s.markers.size();
  return n;
}

HandModel HandModel::load(const std::filesystem::path& path) {
  const std::string file = path.string();
  YAML::Node root;
  try {
    root = YAML::LoadFile(file);
  } catch (const YAML::Exception& e) {
    throw HandModelError(file + ": " + e.what());
  }
  auto fail = [&](const std::string& field, const std::string& what) {
    throw HandModelError(file + ": " + field + ": " + what);
  };
  // Every node is checked for its kind before it is subscripted or converted: yaml-cpp throws
  // its own exceptions (operator[] on a scalar) where a field's message is due.
  if (!root.IsMap()) fail("segments", "missing (the file is not a map)");
  const YAML::Node segs = root["segments"];
  if (!segs || !segs.IsSequence() || segs.size() == 0)
    fail("segments", "missing or not a non-empty sequence");
  std::vector<SegmentSpec> out;
  for (size_t i = 0; i < segs.size(); ++i) {
    const std::string prefix = "segments[" + std::to_string(i) + "].";
    const YAML::Node s = segs[i];
    SegmentSpec spec;
    if (!s.IsMap())
      fail("segments[" + std::to_string(i) + "]", "expected a map of name, parent, markers");
    if (!s["name"] || !s["name"].IsScalar()) fail(prefix + "name", "missing field");
    spec.name = s["name"].as<std::string>();
    const YAML::Node parent = s["parent"];
    if (parent && !parent.IsNull() && !parent.IsScalar())
      fail(prefix + "parent", "expected a segment name (got a map or list)");
    if (parent && !parent.IsNull() && parent.as<std::string>() != "") {
      const std::string pname = parent.as<std::string>();
      for (size_t j = 0; j < out.size(); ++j)
        if (out[j].name == pname) spec.parent = static_cast<int>(j);
      if (spec.parent < 0) fail(prefix + "parent", "unknown or later segment '" + pname + "'");
    }
    const YAML::Node markers = s["markers"];
    if (markers) {
      if (!markers.IsSequence()) fail(prefix + "markers", "expected a sequence");
      for (size_t m = 0; m < markers.size(); ++m) {
        const std::string mp = prefix + "markers[" + std::to_string(m) + "].";
        MarkerSpec marker;
        if (!markers[m].IsMap())
          fail(prefix + "markers[" + std::to_string(m) + "]", "expected a map of name, position");
        if (!markers[m]["name"]) fail(mp + "name", "missing field");
        if (!markers[m]["name"].IsScalar())
          fail(mp + "name", "expected a name (got a map or list)");
        marker.name = markers[m]["name"].as<std::string>();
        const YAML::Node pos = markers[m]["position"];
        if (!pos || !pos.IsSequence() || pos.size() != 3)
          fail(mp + "position", "expected [x, y, z] in mm");
        try {
          for (int k = 0; k < 3; ++k)
            marker.position[k] = pos[k].as<double>();
        } catch (const YAML::Exception&) {
          fail(mp + "position", "expected numbers");
        }
        spec.markers.push_back(std::move(marker));
      }
    }
    if (const YAML::Node ref = s["reference"]) {
      if (!ref.IsMap()) fail(prefix + "reference", "expected a map of rotation, translation");
      const YAML::Node q = ref["rotation"], t = ref["translation"];
      if (!q || !q.IsSequence() || q.size() != 4)
        fail(prefix + "reference.rotation", "expected a quaternion [w, x, y, z]");
      if (!t || !t.IsSequence() || t.size() != 3)
        fail(prefix + "reference.translation", "expected [x, y, z] in mm");
      try {
        Eigen::Quaterniond quat(q[0].as<double>(), q[1].as<double>(), q[2].as<double>(),
                                q[3].as<double>());
        if (std::abs(quat.norm() - 1) > 1e-3)
          fail(prefix + "reference.rotation",
               "not a unit quaternion (norm " + std::to_string(quat.norm()) + ")");
        spec.reference.linear() = quat.normalized().toRotationMatrix();
        spec.reference.translation() =
            Eigen::Vector3d(t[0].as<double>(), t[1].as<double>(), t[2].as<double>());
        spec.has_reference = true;
      } catch (const YAML::Exception&) {
        fail(prefix + "reference", "expected numbers");
      }
    }
    out.push_back(std::move(spec));
  }
  try {
    return HandModel(std::move(out));
  } catch (const HandModelError& e) {
    throw HandModelError(file + ": " + e.what());
  }
}

void HandModel::save(const std::filesystem::path& path) const {
  YAML::Emitter y;
  y << YAML::Comment(
      "handscan hand model. Segment frame: origin at the proximal joint centre, x along the "
      "bone towards distal, z dorsal, y = z x x. Marker positions in mm in that frame.");
  y << YAML::BeginMap << YAML::Key << "units" << YAML::Value << "mm";
  y << YAML::Key << "segments" << YAML::Value << YAML::BeginSeq;
  for (const auto& s : segments_) {
    y << YAML::BeginMap << YAML::Key << "name" << YAML::Value << s.name;
    y << YAML::Key << "parent" << YAML::Value;
    if (s.parent < 0)
      y << YAML::Null;
    else
      y << segments_[s.parent].name;
    y << YAML::Key << "markers" << YAML::Value << YAML::BeginSeq;
    for (const auto& m : s.markers) {
      y << YAML::Flow << YAML::BeginMap << YAML::Key << "name" << YAML::Value << m.name;
      y << YAML::Key << "position" << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (int k = 0; k < 3; ++k)
        y << m.position[k];
      y << YAML::EndSeq << YAML::EndMap;
    }
    y << YAML::EndSeq;
    if (s.has_reference) {
      const Eigen::Quaterniond q(s.reference.linear());
      const Eigen::Vector3d& t = s.reference.translation();
      y << YAML::Key << "reference" << YAML::Value << YAML::BeginMap;
      y << YAML::Key << "rotation" << YAML::Value << YAML::Flow << YAML::BeginSeq << q.w() << q.x()
        << q.y() << q.z() << YAML::EndSeq;
      y << YAML::Key << "translation" << YAML::Value << YAML::Flow << YAML::BeginSeq << t.x()
        << t.y() << t.z() << YAML::EndSeq << YAML::EndMap;
    }
    y << YAML::EndMap;
  }
  y << YAML::EndSeq << YAML::EndMap;
  std::ofstream f(path);
  if (!f) throw HandModelError(path.string() + ": cannot write");
  f << y.c_str() << "\n";
}

}  // namespace handscan
