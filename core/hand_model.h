// The hand as data: segments, their parent tree and each segment's markers, read from
// hand.yaml. Segment frame: origin at the proximal joint centre, x along the bone towards
// distal, z towards the dorsal (back-of-hand) side, y = z × x; millimetres.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace handscan {

class HandModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct MarkerSpec {
  std::string name;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // mm, in the segment frame
};

struct SegmentSpec {
  std::string name;
  int parent = -1;  // index into HandModel::segments(), -1 for the root
  std::vector<MarkerSpec> markers;
  // World ← segment in the reference pose, when the model has one (the labeller needs it: the
  // joint offsets between segments and the starting layout of the first frame).
  bool has_reference = false;
  Eigen::Isometry3d reference = Eigen::Isometry3d::Identity();
};

// Immutable after load; safe to share read-only between threads.
class HandModel {
 public:
  HandModel() = default;
  // Segments must list parents before children; exactly one root.
  explicit HandModel(std::vector<SegmentSpec> segments);

  static HandModel load(const std::filesystem::path& path);
  void save(const std::filesystem::path& path) const;

  const std::vector<SegmentSpec>& segments() const { return segments_; }
  int segmentIndex(const std::string& name) const;  // -1 when absent
  std::vector<int> children(int segment) const;
  size_t markerCount() const;

 private:
  std::vector<SegmentSpec> segments_;
};

// The 18 segment names of the rig (digit 1 = distal), in tree order: parents first.
const std::vector<std::string>& standardSegmentNames();

}  // namespace handscan
