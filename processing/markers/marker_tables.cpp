#include "processing/markers/marker_tables.h"

#include <cmath>
#include <stdexcept>

#include "core/rigid.h"

namespace handscan {
namespace fs = std::filesystem;

MarkerTables::MarkerTables(const fs::path& dir, const HandModel& model, double rate_hz)
    : dir_(dir), model_(model) {
  if (!(rate_hz > 0))
    throw std::invalid_argument("rate: expected a frame rate > 0 Hz (got '" +
                                std::to_string(rate_hz) + "')");
  markers_.open(dir / "markers.csv");
  segments_.open(dir / "segments.csv");
  if (!markers_) throw std::runtime_error((dir / "markers.csv").string() + ": cannot write");
  if (!segments_) throw std::runtime_error((dir / "segments.csv").string() + ": cannot write");
  markers_ << "seq,segment,marker,x,y,z,residual_px,n_views\n";
  segments_ << "seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid\n";
  markers_.precision(6);
  segments_.precision(9);
  c3d_.frame_rate_hz = rate_hz;
  for (const auto& s : model.segments())
    for (const auto& m : s.markers) {
      c3d_.labels.push_back(m.name);
      c3d_.descriptions.push_back(s.name);
    }
}

void MarkerTables::add(uint64_t k, const MarkerFrame& r) {
  if (last_ && k <= *last_)
    throw std::invalid_argument("seq: expected sets in increasing order (got " + std::to_string(k) +
                                " after " + std::to_string(*last_) + ")");
  if (!first_) first_ = k;
  // The seqs between the previous set and this one: frames of invalid points.
  if (last_)
    for (uint64_t g = *last_ + 1; g < k; ++g, ++gaps_)
      c3d_.frames.emplace_back(c3d_.labels.size());
  last_ = k;
  const auto& segs = model_.segments();
  std::vector<std::vector<int>> found(segs.size());
  for (size_t s = 0; s < segs.size(); ++s)
    found[s].assign(segs[s].markers.size(), -1);
  for (size_t i = 0; i < r.markers.size(); ++i)
    if (r.labels.segment[i] >= 0)
      found[static_cast<size_t>(r.labels.segment[i])][static_cast<size_t>(r.labels.marker[i])] =
          static_cast<int>(i);
  auto& frame = c3d_.frames.emplace_back();
  for (size_t s = 0; s < segs.size(); ++s)
    for (size_t m = 0; m < segs[s].markers.size(); ++m) {
      markers_ << k << ',' << segs[s].name << ',' << segs[s].markers[m].name;
      const int i = found[s][m];
      auto& point = frame.emplace_back();
      if (i >= 0) {
        const Marker3D& x = r.markers[static_cast<size_t>(i)];
        point = {x.position.x(), x.position.y(),
                 x.position.z(), std::sqrt(x.covariance.trace() / 3),
                 true,           0};
        markers_ << ',' << x.position.x() << ',' << x.position.y() << ',' << x.position.z() << ','
                 << x.residual_px << ',' << x.views.size() << '\n';
      } else {
        markers_ << ",,,,,0\n";
      }
    }
  for (size_t i = 0; i < r.markers.size(); ++i)
    if (r.labels.segment[i] < 0) {
      const Marker3D& x = r.markers[i];
      markers_ << k << ",-,-," << x.position.x() << ',' << x.position.y() << ',' << x.position.z()
               << ',' << x.residual_px << ',' << x.views.size() << '\n';
    }
  for (size_t s = 0; s < segs.size(); ++s) {
    const SegmentMotion& m = r.labels.segments[s];
    segments_ << k << ',' << segs[s].name;
    if (m.valid) {
      const Eigen::Quaterniond q = canonical(Eigen::Quaterniond(m.world_from_segment.linear()));
      const Eigen::Vector3d& t = m.world_from_segment.translation();
      segments_ << ',' << q.w() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ',' << t.x()
                << ',' << t.y() << ',' << t.z() << ',' << m.rms_mm << ",1\n";
    } else {
      segments_ << ",,,,,,,,,0\n";
    }
  }
}

void MarkerTables::finish() {
  markers_.close();
  segments_.close();
  if (!markers_) throw std::runtime_error((dir_ / "markers.csv").string() + ": write failed");
  if (!segments_) throw std::runtime_error((dir_ / "segments.csv").string() + ": write failed");
  if (!c3d_.frames.empty()) writeC3d(dir_ / "markers.c3d", c3d_);
}

}  // namespace handscan
