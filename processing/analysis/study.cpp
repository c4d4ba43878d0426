#include "processing/analysis/study.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "core/csv.h"

namespace handscan {

namespace fs = std::filesystem;

std::vector<int> Study::scannerCameras() const {
  std::vector<int> out;
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    if (rig.cameras[c].role == CameraRole::kScanner) out.push_back(static_cast<int>(c));
  return out;
}

CsvTable::CsvTable(const fs::path& path) : path_(path) {
  std::ifstream f(path);
  if (!f) throw StudyError(path.string() + ": cannot open");
  std::string line;
  if (!std::getline(f, line)) throw StudyError(path.string() + ": empty (expected a header)");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  header_ = splitCsvLine(line);
  size_t n = 1;
  while (std::getline(f, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    auto cells = splitCsvLine(line);
    if (cells.size() != header_.size())
      throw StudyError(path.string() + ": line " + std::to_string(n) + ": expected " +
                       std::to_string(header_.size()) + " cells (got " +
                       std::to_string(cells.size()) + ")");
    cells_.push_back(std::move(cells));
    lines_.push_back(n);
  }
}

bool CsvTable::has(const std::string& name) const {
  return std::find(header_.begin(), header_.end(), name) != header_.end();
}

size_t CsvTable::column(const std::string& name) const {
  for (size_t i = 0; i < header_.size(); ++i)
    if (header_[i] == name) return i;
  throw StudyError(path_.string() + ": header: no column '" + name + "'");
}

std::string CsvTable::where(size_t row, size_t column) const {
  return path_.string() + ": line " + std::to_string(lines_[row]) + ": " + header_[column];
}

double CsvTable::number(size_t row, size_t column) const {
  const std::string& s = cells_[row][column];
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || !std::isfinite(v))
    throw StudyError(where(row, column) + ": expected a number (got '" + s + "')");
  return v;
}

namespace {

std::string setDir(int64_t seq) {
  char b[32];
  std::snprintf(b, sizeof b, "set_%06lld", static_cast<long long>(seq));
  return b;
}

}  // namespace

StudyPose blankPose(const HandModel& model, int64_t seq) {
  StudyPose p;
  p.seq = seq;
  const auto& segs = model.segments();
  p.world_from_segment.assign(segs.size(), std::nullopt);
  p.markers.resize(segs.size());
  for (size_t k = 0; k < segs.size(); ++k)
    p.markers[k].assign(segs[k].markers.size(), Eigen::Vector3d::Constant(std::nan("")));
  return p;
}

void readSegmentMotions(const CsvTable& t, const std::string& pose_column, const HandModel& model,
                        const std::function<StudyPose*(int64_t)>& pose_of) {
  const size_t cs = t.column(pose_column), cg = t.column("segment");
  const bool with_valid = t.has("valid");
  const size_t cv = with_valid ? t.column("valid") : 0;
  const size_t cq[4] = {t.column("qw"), t.column("qx"), t.column("qy"), t.column("qz")};
  const size_t ct[3] = {t.column("tx"), t.column("ty"), t.column("tz")};
  for (size_t r = 0; r < t.rows(); ++r) {
    StudyPose* pose = pose_of(static_cast<int64_t>(t.number(r, cs)));
    if (!pose) continue;
    const int k = model.segmentIndex(t.cell(r, cg));
    if (k < 0) throw StudyError(t.where(r, cg) + ": unknown segment '" + t.cell(r, cg) + "'");
    if (with_valid && t.number(r, cv) == 0)
      continue;  // an invalid fit: no motion, never a stale one
    Eigen::Quaterniond q(t.number(r, cq[0]), t.number(r, cq[1]), t.number(r, cq[2]),
                         t.number(r, cq[3]));
    if (std::abs(q.norm() - 1) > 1e-3)
      throw StudyError(t.where(r, cq[0]) + ": quaternion norm " + std::to_string(q.norm()) +
                       " (expected 1)");
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(t.number(r, ct[0]), t.number(r, ct[1]), t.number(r, ct[2]));
    pose->world_from_segment[k] = T;
  }
}

void readSegmentMarkers(const CsvTable& t, const std::string& pose_column, const HandModel& model,
                        const std::function<StudyPose*(int64_t)>& pose_of) {
  const size_t cs = t.column(pose_column), cg = t.column("segment"), cm = t.column("marker");
  const size_t cx = t.column("x"), cy = t.column("y"), cz = t.column("z");
  for (size_t r = 0; r < t.rows(); ++r) {
    // Unlabelled points ('-') and markers not reconstructed (empty cells) leave NaN.
    if (t.cell(r, cg) == "-" || t.empty(r, cx)) continue;
    StudyPose* pose = pose_of(static_cast<int64_t>(t.number(r, cs)));
    if (!pose) continue;
    const int k = model.segmentIndex(t.cell(r, cg));
    if (k < 0) throw StudyError(t.where(r, cg) + ": unknown segment '" + t.cell(r, cg) + "'");
    const auto& ms = model.segments()[k].markers;
    const auto m = std::find_if(ms.begin(), ms.end(),
                                [&](const MarkerSpec& x) { return x.name == t.cell(r, cm); });
    if (m == ms.end())
      throw StudyError(t.where(r, cm) + ": unknown marker '" + t.cell(r, cm) + "'");
    pose->markers[k][m - ms.begin()] =
        Eigen::Vector3d(t.number(r, cx), t.number(r, cy), t.number(r, cz));
  }
}

Study openProcessedStudy(const fs::path& dir) {
  Study s;
  s.source = dir.string();
  for (const char* f : {"rig.yaml", "hand.yaml", "segments.csv", "markers.csv", "range"})
    if (!fs::exists(dir / f))
      throw StudyError((dir / f).string() +
                       ": missing (is this a folder written by `handscan process`, with its "
                       "one-shot pass?)");
  try {
    s.rig = loadRig(dir / "rig.yaml");
    s.model = HandModel::load(dir / "hand.yaml");
  } catch (const std::exception& e) {
    throw StudyError(e.what());
  }
  // The poses: sets with range images.
  std::vector<int64_t> seqs;
  for (const auto& e : fs::directory_iterator(dir / "range")) {
    const std::string n = e.path().filename().string();
    if (n.rfind("set_", 0) != 0) continue;
    int64_t v = 0;
    const auto [end, ec] = std::from_chars(n.data() + 4, n.data() + n.size(), v);
    if (ec != std::errc() || end != n.data() + n.size())
      throw StudyError(e.path().string() + ": expected set_NNNNNN");
    seqs.push_back(v);
  }
  std::sort(seqs.begin(), seqs.end());
  if (seqs.empty()) throw StudyError((dir / "range").string() + ": no set_NNNNNN folders");
  std::map<int64_t, size_t> index;
  for (size_t i = 0; i < seqs.size(); ++i) {
    index[seqs[i]] = i;
    s.poses.push_back(blankPose(s.model, seqs[i]));
  }
  auto pose_of = [&](int64_t seq) -> StudyPose* {
    const auto it = index.find(seq);
    return it == index.end() ? nullptr : &s.poses[it->second];
  };
  readSegmentMotions(CsvTable(dir / "segments.csv"), "seq", s.model, pose_of);
  readSegmentMarkers(CsvTable(dir / "markers.csv"), "seq", s.model, pose_of);
  const std::vector<int> scanners = s.scannerCameras();
  if (scanners.empty()) throw StudyError((dir / "rig.yaml").string() + ": no scanner cameras");
  s.load_views = [dir, scanners, rig = s.rig, seqs](size_t pose) {
    std::vector<StudyView> views;
    for (int c : scanners) {
      const fs::path p = dir / "range" / setDir(seqs.at(pose)) / (rig.cameras[c].name + ".npy");
      if (!fs::exists(p)) continue;  // that camera's frame was missing in this set
      StudyView v;
      v.camera = c;
      try {
        v.depth = readNpy(p);
      } catch (const std::exception& e) {
        throw StudyError(e.what());
      }
      if (v.depth.rows != rig.cameras[c].height || v.depth.cols != rig.cameras[c].width)
        throw StudyError(p.string() + ": " + std::to_string(v.depth.cols) + "×" +
                         std::to_string(v.depth.rows) + " (the camera is " +
                         std::to_string(rig.cameras[c].width) + "×" +
                         std::to_string(rig.cameras[c].height) + ")");
      views.push_back(std::move(v));
    }
    return views;
  };
  return s;
}

}  // namespace handscan
