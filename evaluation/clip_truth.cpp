#include "evaluation/clip_truth.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/rigid.h"
#include "simulator/clip.h"

namespace handscan::sim {
namespace fs = std::filesystem;
namespace {

// Rows of a CSV file with a header; each row handed over with its line number.
template <class Row>
void readRows(const fs::path& p, size_t columns, Row&& row) {
  std::ifstream f(p);
  if (!f) throw std::runtime_error(p.string() + ": cannot read");
  std::string line;
  std::getline(f, line);
  std::vector<std::string> header;
  {
    std::stringstream s(line);
    std::string c;
    while (std::getline(s, c, ','))
      header.push_back(c);
  }
  if (header.size() < columns)
    throw std::runtime_error(p.string() + ": line 1: expected " + std::to_string(columns) +
                             " columns (got '" + line + "')");
  for (int n = 2; std::getline(f, line); ++n) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string c;
    while (std::getline(s, c, ','))
      cells.push_back(c);
    if (cells.size() < columns)
      throw std::runtime_error(p.string() + ": line " + std::to_string(n) + ": expected " +
                               std::to_string(columns) + " cells (got '" + line + "')");
    auto number = [&](size_t i) {
      try {
        size_t end = 0;
        const double v = std::stod(cells[i], &end);
        if (end == cells[i].size()) return v;
      } catch (const std::exception&) {
      }
      throw std::runtime_error(p.string() + ": line " + std::to_string(n) + ": " + header[i] +
                               ": expected a number (got '" + cells[i] + "')");
    };
    row(cells, number);
  }
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Whether camera `cam` shows the marker at `x`: it projects inside the image onto a green-dominant
// cell. Judged on the image itself, independently of the detector's filters.
bool shows(const CameraCalibration& cam, const cv::Mat& img, const Eigen::Vector3d& x,
           float threshold) {
  const auto p = cam.project(x);
  if (!p || p->x() < 1 || p->y() < 1 || p->x() > img.cols - 3 || p->y() > img.rows - 3)
    return false;
  if (img.channels() != 1) return false;
  const int cx = static_cast<int>(p->x()) / 2 * 2, cy = static_cast<int>(p->y()) / 2 * 2;
  const int g = img.at<uint8_t>(cy, cx + 1) + img.at<uint8_t>(cy + 1, cx);
  const int rb = std::max(img.at<uint8_t>(cy, cx), img.at<uint8_t>(cy + 1, cx + 1));
  return g / 2.0 - rb > threshold;
}

}  // namespace

bool hasClipTruth(const fs::path& clip) {
  return fs::exists(clip / "truth" / "markers.csv");
}

ClipTruth loadClipTruth(const fs::path& clip) {
  ClipTruth t;
  readRows(clip / "truth" / "markers.csv", 6, [&](const auto& r, const auto& num) {
    t.markers[{static_cast<int>(num(0)), r[1], r[2]}] = Eigen::Vector3d(num(3), num(4), num(5));
  });
  const fs::path segments = clip / "truth" / "segments.csv";
  if (fs::exists(segments))
    readRows(segments, 9, [&](const auto& r, const auto& num) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() =
          Eigen::Quaterniond(num(2), num(3), num(4), num(5)).normalized().toRotationMatrix();
      T.translation() = Eigen::Vector3d(num(6), num(7), num(8));
      t.segments[{static_cast<int>(num(0)), r[1]}] = T;
    });
  return t;
}

fs::path truthDepthPath(const fs::path& clip, int pose, const std::string& camera) {
  return clip / "truth" / "depth" / poseDir(pose) / (camera + ".npy");
}

fs::path truthLitPath(const fs::path& clip, int pose, const std::string& camera) {
  return clip / "truth" / "lit" / poseDir(pose) / (camera + ".png");
}

fs::path truthSurfacePath(const fs::path& clip, int pose) {
  return clip / "truth" / "surface" / (poseDir(pose) + ".ply");
}

void MarkerTruthScore::add(int k, const MarkerFrame& r, const std::vector<cv::Mat>& imgs) {
  const auto& segs = model_.segments();
  ++sets_;
  for (size_t i = 0; i < r.markers.size(); ++i) {
    const Eigen::Vector3d& x = r.markers[i].position;
    if (r.labels.segment[i] < 0) {
      ++unlabelled_;
      continue;
    }
    // The nearest truth marker of this pose names what the point really is.
    double best = 1e18;
    std::tuple<int, std::string, std::string> who;
    for (size_t s = 0; s < segs.size(); ++s)
      for (const auto& mm : segs[s].markers) {
        const auto key = std::make_tuple(k, segs[s].name, mm.name);
        const auto it = truth_.markers.find(key);
        if (it == truth_.markers.end()) continue;
        const double d = (it->second - x).norm();
        if (d < best) best = d, who = key;
      }
    ++labelled_;
    const auto& seg = segs[static_cast<size_t>(r.labels.segment[i])];
    const auto key =
        std::make_tuple(k, seg.name, seg.markers[static_cast<size_t>(r.labels.marker[i])].name);
    if (key == who) ++correct_;
    const auto it = truth_.markers.find(key);
    if (it != truth_.markers.end()) err_mm_.push_back((it->second - x).norm());
  }
  for (size_t s = 0; s < segs.size(); ++s)
    for (const auto& mm : segs[s].markers) {
      const auto it = truth_.markers.find({k, segs[s].name, mm.name});
      if (it == truth_.markers.end()) continue;
      int views = 0;
      for (size_t c = 0; c < rig_.cameras.size() && c < imgs.size(); ++c)
        views += !imgs[c].empty() &&
                 shows(rig_.cameras[c], imgs[c], it->second, r.detections[c].threshold);
      if (views < 2) continue;
      ++seen2_;
      for (const auto& x : r.markers)
        if ((x.position - it->second).norm() < 2.0) {
          ++seen2_found_;
          break;
        }
    }
  for (size_t s = 0; s < segs.size(); ++s) {
    const SegmentMotion& m = r.labels.segments[s];
    const auto it = truth_.segments.find({k, segs[s].name});
    if (!m.valid || it == truth_.segments.end()) continue;
    ++valid_segs_;
    rot_deg_.push_back(rotationAngleDeg(it->second.linear(), m.world_from_segment.linear()));
    trans_mm_.push_back((it->second.translation() - m.world_from_segment.translation()).norm());
  }
}

MarkerTruthSummary MarkerTruthScore::summary() const {
  MarkerTruthSummary s;
  double sum2 = 0;
  for (double e : err_mm_)
    sum2 += e * e;
  s.marker_rms_mm = err_mm_.empty() ? NAN : std::sqrt(sum2 / err_mm_.size());
  s.marker_max_mm = err_mm_.empty() ? NAN : *std::max_element(err_mm_.begin(), err_mm_.end());
  s.labelled = labelled_;
  s.labels_correct = correct_;
  s.unlabelled = unlabelled_;
  s.seen_by_2_cameras = seen2_;
  s.seen_by_2_reconstructed = seen2_found_;
  s.valid_segments = valid_segs_;
  s.segments_expected = model_.segments().size() * sets_;
  s.rotation_median_deg = median(rot_deg_);
  s.translation_median_mm = median(trans_mm_);
  s.rotation_max_deg = rot_deg_.empty() ? NAN : *std::max_element(rot_deg_.begin(), rot_deg_.end());
  return s;
}

}  // namespace handscan::sim
