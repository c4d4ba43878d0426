#include "processing/calibration/bump_check.h"

#include <algorithm>
#include <stdexcept>

#include "processing/calibration/statistics.h"
#include "processing/markers/marker_pipeline.h"
#include "processing/markers/triangulate.h"

namespace handscan::calib {
namespace {
using detail::median;

PixelFormat formatOf(const cv::Mat& image) {
  return image.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8;
}

}  // namespace

BumpReport checkBumpedCameras(const store::Recording& rec, const RigCalibration& rig,
                              const BumpOptions& o, const std::function<void(int, int)>& progress) {
  const auto& names = rec.cameras();
  // The recording's cameras in the calibration's order.
  std::vector<int> column(rig.cameras.size(), -1);
  for (size_t c = 0; c < rig.cameras.size(); ++c) {
    const auto it = std::find(names.begin(), names.end(), rig.cameras[c].name);
    if (it == names.end())
      throw std::invalid_argument("calibration: camera " + rig.cameras[c].name +
                                  " is not in the recording " + rec.folder().string());
    column[c] = static_cast<int>(it - names.begin());
  }
  std::vector<store::RecordingSet> sets;
  for (const auto& s : rec.sets())
    if (s.has_frames) sets.push_back(s);
  if (sets.empty())
    throw std::invalid_argument(rec.folder().string() + ": no frame set has frames");
  const size_t step =
      std::max<size_t>(1, sets.size() / static_cast<size_t>(std::max(1, o.max_sets)));
  std::vector<store::RecordingSet> picked;
  for (size_t k = 0; k < sets.size() && picked.size() < static_cast<size_t>(o.max_sets); k += step)
    picked.push_back(sets[k]);

  const size_t nc = rig.cameras.size();
  BumpReport report;
  report.cameras.resize(nc);
  // Where each camera should see the markers the others triangulated, per set read.
  std::vector<std::vector<std::pair<size_t, Eigen::Vector2d>>> predicted(nc);
  std::vector<std::vector<std::vector<Blob2D>>> blobs_of_set;
  const Triangulator triangulator(rig);
  for (size_t k = 0; k < picked.size(); ++k) {
    const std::vector<cv::Mat> images = rec.images(picked[k]);
    std::vector<MarkerImage> views(nc);
    for (size_t c = 0; c < nc; ++c) {
      const cv::Mat& im = images[static_cast<size_t>(column[c])];
      if (!im.empty()) views[c] = {im.data, im.cols, im.rows, formatOf(im)};
    }
    std::vector<std::vector<Blob2D>> blobs(nc);
    const std::vector<Detections> detections = detectAll(rig, views, MarkerOptions{});
    for (size_t c = 0; c < nc; ++c)
      blobs[c] = detections[c].blobs;
    const std::vector<Marker3D> markers = triangulator.solve(blobs);
    report.markers += static_cast<int>(markers.size());
    for (const auto& m : markers) {
      for (size_t c = 0; c < nc; ++c) {
        // The point from the other cameras' views only.
        std::vector<const PinholeModel*> cams;
        std::vector<Eigen::Vector2d> px;
        for (const auto& [cam, det] : m.views) {
          if (static_cast<size_t>(cam) == c) continue;
          cams.push_back(&rig.cameras[static_cast<size_t>(cam)]);
          const Blob2D& b = blobs[static_cast<size_t>(cam)][static_cast<size_t>(det)];
          px.emplace_back(b.u, b.v);
        }
        if (cams.size() < 3) continue;
        Eigen::Vector3d x = m.position;
        refinePoint(cams, px, &x);
        if (const auto p = rig.cameras[c].project(x)) predicted[c].emplace_back(k, *p);
      }
    }
    blobs_of_set.push_back(std::move(blobs));
    ++report.sets;
    if (progress) progress(static_cast<int>(k + 1), static_cast<int>(picked.size()));
  }

  // Two passes per camera: the unambiguous nearest detections within the wide gate give a
  // robust (per-axis median) offset; then the detections within a narrow gate of the
  // predictions moved by it give the offset reported. A moved camera shifts all its markers
  // together; occluded markers and neighbours taken for them do not.
  auto match = [&](size_t c, const Eigen::Vector2d& shift, double gate, bool unique) {
    std::vector<Eigen::Vector2d> res;
    for (const auto& [k, p] : predicted[c]) {
      const Eigen::Vector2d q = p + shift;
      double d1 = gate, d2 = 1e300;
      const Blob2D* best = nullptr;
      for (const auto& b : blobs_of_set[k][c]) {
        const double d = (Eigen::Vector2d(b.u, b.v) - q).norm();
        if (d < d1) {
          d2 = d1;
          d1 = d;
          best = &b;
        } else if (d < d2) {
          d2 = d;
        }
      }
      if (best && (!unique || d2 > 2 * d1)) res.push_back(Eigen::Vector2d(best->u, best->v) - p);
    }
    return res;
  };
  auto axisMedian = [](const std::vector<Eigen::Vector2d>& r) {
    std::vector<double> x, y;
    for (const auto& v : r)
      x.push_back(v.x()), y.push_back(v.y());
    return Eigen::Vector2d(median(x), median(y));
  };
  std::vector<double> offsets;
  for (size_t c = 0; c < nc; ++c) {
    auto& b = report.cameras[c];
    b.name = rig.cameras[c].name;
    const auto wide = match(c, Eigen::Vector2d::Zero(), o.gate_px, true);
    const Eigen::Vector2d first = axisMedian(wide);
    const auto narrow = match(c, first, o.narrow_gate_px, false);
    b.matches = static_cast<int>(narrow.size());
    b.offset_px = axisMedian(narrow);
    std::vector<double> spread;
    for (const auto& r : narrow)
      spread.push_back((r - b.offset_px).norm());
    b.spread_px = median(spread);
    b.judged = b.matches >= o.min_matches;
    if (b.judged) offsets.push_back(b.offset_px.norm());
  }
  report.rig_median_px = median(offsets);
  for (auto& b : report.cameras) {
    b.moved = b.judged && b.offset_px.norm() > o.flag_px;
    if (b.moved) report.moved.push_back(b.name);
  }
  return report;
}

}  // namespace handscan::calib
