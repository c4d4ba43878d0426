#include "recording/recording.h"

#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "core/calibration.h"
#include "core/csv.h"
#include "store/manifest.h"

namespace handscan::store {
namespace fs = std::filesystem;
namespace {

std::string poseDirName(uint64_t pose) {
  char b[32];
  std::snprintf(b, sizeof b, "pose_%04llu", static_cast<unsigned long long>(pose));
  return b;
}

// A CSV file with a header line, cells by column name. Rows that do not parse are reported.
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  int column(const std::string& name) const {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    return -1;
  }
};

bool readCsv(const fs::path& p, CsvTable* t) {
  std::ifstream f(p);
  if (!f) return false;
  std::string line;
  if (!std::getline(f, line)) return true;
  t->header = splitCsvLine(line);
  while (std::getline(f, line))
    if (!line.empty()) t->rows.push_back(splitCsvLine(line));
  return true;
}

bool parseU64(const std::string& s, uint64_t* v) {
  if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) return false;
  try {
    *v = std::stoull(s);
  } catch (const std::exception&) {
    return false;
  }
  return true;
}

bool parseI64(const std::string& s, int64_t* v) {
  if (s.empty()) return false;
  try {
    size_t end = 0;
    *v = std::stoll(s, &end);
    return end == s.size();
  } catch (const std::exception&) {
    return false;
  }
}

cv::Mat toMat(const StoredFrame& f) {
  const RecordHeader& h = f.header;
  const int w = static_cast<int>(h.width), ht = static_cast<int>(h.height);
  if (h.format == PixelFormat::kRGB8) {
    const cv::Mat rgb(ht, w, CV_8UC3, const_cast<uint8_t*>(f.pixels.data()));
    cv::Mat bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);  // OpenCV's order, as cv::imread gives a PNG
    return bgr;
  }
  cv::Mat m(ht, w, CV_8UC1);
  std::memcpy(m.data, f.pixels.data(), std::min(f.pixels.size(), m.total()));
  return m;
}

}  // namespace

const char* toString(RecordingKind kind) {
  return kind == RecordingKind::kClip ? "clip" : "session";
}

std::string setDirName(uint64_t seq) {
  char b[40];
  std::snprintf(b, sizeof b, "set_%06llu", static_cast<unsigned long long>(seq));
  return b;
}

Recording::Recording(const fs::path& folder) : folder_(folder) {
  if (fs::exists(folder / "clip.yaml")) {
    kind_ = RecordingKind::kClip;
    openClip();
  } else if (fs::exists(folder / "manifest.json")) {
    kind_ = RecordingKind::kSession;
    openSession();
  } else {
    throw std::invalid_argument(folder.string() +
                                ": neither a clip (clip.yaml) nor a session (manifest.json)");
  }
}

Recording::~Recording() = default;
Recording::Recording(Recording&&) noexcept = default;

fs::path Recording::calibrationPath() const {
  return folder_ / calibration_file_;
}

fs::path Recording::handModelPath() const {
  return folder_ / "hand.yaml";
}

void Recording::openClip() {
  calibration_file_ = "rig.yaml";
  const fs::path yaml = folder_ / "clip.yaml";
  int poses = -1;
  // Which poses the projector lit: listed (a calibration clip), else all of them or none.
  bool all_lit = false;
  std::set<int> lit;
  try {
    const YAML::Node y = YAML::LoadFile(yaml.string());
    if (y["poses"]) {
      poses = y["poses"].as<int>();
      if (poses < 0)
        throw std::invalid_argument(yaml.string() + ": poses: expected a count >= 0 (got '" +
                                    std::to_string(poses) + "')");
    }
    if (const YAML::Node p = y["projector_lit"]) {
      if (!p.IsSequence())
        throw std::invalid_argument(yaml.string() + ": projector_lit: expected a list of poses");
      for (const auto& k : p)
        lit.insert(k.as<int>());
    } else if (y["effects"] && y["effects"]["projector"]) {
      all_lit = y["effects"]["projector"].as<bool>();
    }
  } catch (const YAML::Exception& e) {
    throw std::invalid_argument(yaml.string() + ": " + e.what());
  }
  if (!fs::exists(calibrationPath()))
    throw std::invalid_argument(calibrationPath().string() + ": missing; a clip carries its rig");
  for (const auto& c : loadRig(calibrationPath()).cameras) {
    cameras_.push_back(c.name);
    clip_sizes_.emplace_back(c.width, c.height);
  }
  if (poses < 0) {  // an older clip.yaml: the pose folders from 0 on
    poses = 0;
    while (fs::is_directory(folder_ / "frames" / poseDirName(static_cast<uint64_t>(poses))))
      ++poses;
  }
  for (int k = 0; k < poses; ++k) {
    RecordingSet s;
    s.seq = static_cast<uint64_t>(k);
    s.outcome = "complete";
    s.projector_lit = all_lit || lit.count(k) > 0;
    const fs::path dir = folder_ / "frames" / poseDirName(s.seq);
    if (fs::is_directory(dir))
      for (const auto& name : cameras_)
        s.cameras += fs::exists(dir / (name + ".png"));
    s.has_frames = s.cameras > 0;
    if (!s.has_frames) s.cause = fs::is_directory(dir) ? kNoCameras : kMissingFolder;
    sets_.push_back(s);
  }
}

void Recording::openSession() {
  const fs::path mpath = folder_ / kManifestFile;
  nlohmann::json m = nlohmann::json::object();
  // A damaged manifest costs its facts (the rate, the clip), not the recording: the store and
  // the tables are read without it, as the Python reader does.
  try {
    if (auto read = SessionManifest::read(folder_)) m = std::move(read->json());
  } catch (const ManifestError& e) {
    problems_.push_back(std::string(e.what()) + ": the session is read without it");
  }
  calibration_file_ = "calibration.yaml";
  if (m.contains("calibration") && m["calibration"].is_string() &&
      !m["calibration"].get<std::string>().empty())
    calibration_file_ = m["calibration"].get<std::string>();
  if (m.contains("spec") && m["spec"].contains("rate_hz")) {
    const auto& r = m["spec"]["rate_hz"];
    if (!r.is_number() || !(r.get<double>() > 0))
      throw std::invalid_argument(
          mpath.string() + ": spec.rate_hz: expected a positive number (got '" + r.dump() + "')");
    rate_hz_ = r.get<double>();
  } else {
    problems_.push_back(mpath.string() + ": spec.rate_hz: missing; times are not known");
  }
  // A session the simulated rig recorded from a clip: which clip, and how many of its poses
  // the cameras served in turn.
  if (m.contains("sim") && m["sim"].is_object() && m["sim"].contains("clip") &&
      m["sim"]["clip"].is_string()) {
    sim_clip_ = m["sim"]["clip"].get<std::string>();
    if (m["sim"].contains("poses_served") && m["sim"]["poses_served"].is_number_unsigned())
      sim_poses_ = m["sim"]["poses_served"].get<int>();
  }

  std::map<uint64_t, RecordingSet> sets;
  // Triggers, then the frame sets emitted for them, then what the store holds: each later
  // source knows more of a set than the one before.
  CsvTable triggers;
  if (readCsv(folder_ / "triggers.csv", &triggers)) {
    const int seq = triggers.column("seq"), t = triggers.column("actual_ns"),
              lit = triggers.column("projector");
    for (size_t i = 0; seq >= 0 && i < triggers.rows.size(); ++i) {
      const auto& row = triggers.rows[i];
      RecordingSet s;
      if (static_cast<size_t>(seq) >= row.size() ||
          !parseU64(row[static_cast<size_t>(seq)], &s.seq)) {
        problems_.push_back((folder_ / "triggers.csv").string() + ": line " +
                            std::to_string(i + 2) + ": seq: expected a number");
        continue;
      }
      if (t >= 0 && static_cast<size_t>(t) < row.size())
        parseI64(row[static_cast<size_t>(t)], &s.trigger_ns);
      if (lit >= 0 && static_cast<size_t>(lit) < row.size())
        s.projector_lit = row[static_cast<size_t>(lit)] == "1";
      s.cause = kNoFrameSet;
      sets[s.seq] = s;
    }
  }
  CsvTable framesets;
  std::vector<uint64_t> said_recorded;  // framesets.csv's recorded = 1
  if (readCsv(folder_ / "framesets.csv", &framesets)) {
    const int seq = framesets.column("seq"), outcome = framesets.column("outcome"),
              t = framesets.column("trigger_ns"), drop = framesets.column("drop_cause"),
              recorded = framesets.column("recorded");
    for (size_t i = 0; seq >= 0 && i < framesets.rows.size(); ++i) {
      const auto& row = framesets.rows[i];
      uint64_t k = 0;
      if (static_cast<size_t>(seq) >= row.size() || !parseU64(row[static_cast<size_t>(seq)], &k)) {
        problems_.push_back((folder_ / "framesets.csv").string() + ": line " +
                            std::to_string(i + 2) + ": seq: expected a number");
        continue;
      }
      RecordingSet& s = sets[k];
      s.seq = k;
      if (outcome >= 0 && static_cast<size_t>(outcome) < row.size())
        s.outcome = row[static_cast<size_t>(outcome)];
      int64_t ns = 0;
      if (t >= 0 && static_cast<size_t>(t) < row.size() &&
          parseI64(row[static_cast<size_t>(t)], &ns))
        s.trigger_ns = ns;
      // The daemon's own word on a set the store dropped, until the store's log says more.
      const bool said = drop >= 0 && static_cast<size_t>(drop) < row.size() &&
                        !row[static_cast<size_t>(drop)].empty();
      s.cause = said ? row[static_cast<size_t>(drop)] : kNotRecorded;
      if (recorded >= 0 && static_cast<size_t>(recorded) < row.size() &&
          row[static_cast<size_t>(recorded)] == "1")
        said_recorded.push_back(k);
    }
  }

  if (fs::exists(folder_ / "store.json")) {
    reader_ = std::make_unique<SessionReader>(folder_);
    cameras_ = reader_->layout().cameras;
    for (const auto& p : reader_->problems())
      problems_.push_back(p);
    for (const auto& d : reader_->dropped()) {
      RecordingSet& s = sets[d.seq];
      s.seq = d.seq;
      s.has_frames = false;
      s.cameras = 0;
      s.cause = d.cause;
    }
    // The manifest's cameras are the rig's: a layout with fewer lost some.
    if (m.contains("cameras") && m["cameras"].is_array() && m["cameras"].size() != cameras_.size())
      contradictions_.push_back(
          (folder_ / "store.json").string() + " lists " + std::to_string(cameras_.size()) +
          " cameras where manifest.json has " + std::to_string(m["cameras"].size()) +
          ": the store's layout is damaged (frames of the others are not read)");
    const auto& lines = reader_->sets();
    for (size_t i = 0; i < lines.size(); ++i) {
      const SetLine& l = lines[i];
      RecordingSet& s = sets[l.seq];
      s.seq = l.seq;
      if (!l.outcome.empty()) s.outcome = l.outcome;
      if (l.trigger_ns) s.trigger_ns = l.trigger_ns;
      s.cameras = 0;
      for (const auto& r : l.records)
        s.cameras += r.camera >= 0;
      s.has_frames = s.cameras > 0;
      s.cause = s.has_frames ? "" : kNoCameras;
      store_line_[l.seq] = i;
    }
    // Sets the daemon saw recorded that the log does not hold (nor drops).
    std::set<uint64_t> logged;
    for (const auto& l : lines)
      logged.insert(l.seq);
    for (const auto& d : reader_->dropped())
      logged.insert(d.seq);
    std::vector<uint64_t> lost;
    for (uint64_t k : said_recorded)
      if (!logged.count(k)) lost.push_back(k);
    if (!lost.empty()) {
      std::string seqs;
      for (size_t i = 0; i < lost.size() && i < 8; ++i)
        seqs += (i ? " " : "") + std::to_string(lost[i]);
      contradictions_.push_back(
          std::to_string(lost.size()) + " sets framesets.csv says were recorded have no line in " +
          (folder_ / "sets.jsonl").string() + " (seq " + seqs + (lost.size() > 8 ? " ..." : "") +
          "): the commit log is cut short or replaced; `handscan session repair " +
          folder_.string() + "` recovers the sets whose records are whole");
    }
  } else if (!said_recorded.empty() && m.contains("store")) {
    contradictions_.push_back(std::to_string(said_recorded.size()) +
                              " sets framesets.csv says were recorded, but " +
                              (folder_ / "store.json").string() +
                              " is missing: the store's layout is gone (no frame can be read)");
  } else {
    // Before the store: frames/set_NNNNNN/<camera>.png, or no frames at all.
    if (m.contains("cameras") && m["cameras"].is_array())
      for (const auto& c : m["cameras"])
        if (c.contains("name") && c["name"].is_string()) cameras_.push_back(c["name"]);
    if (cameras_.empty() && fs::exists(calibrationPath()))
      for (const auto& c : loadRig(calibrationPath()).cameras)
        cameras_.push_back(c.name);
    std::error_code ec;
    if (fs::is_directory(folder_ / "frames", ec))
      for (const auto& e : fs::directory_iterator(folder_ / "frames")) {
        const std::string n = e.path().filename().string();
        uint64_t k = 0;
        if (!e.is_directory() || n.rfind("set_", 0) != 0 || !parseU64(n.substr(4), &k)) continue;
        RecordingSet& s = sets[k];
        s.seq = k;
        s.cameras = 0;
        for (const auto& name : cameras_)
          s.cameras += fs::exists(e.path() / (name + ".png"));
        s.has_frames = s.cameras > 0;
        s.cause = s.has_frames ? "" : kNoCameras;
      }
  }
  for (auto& [k, s] : sets)
    sets_.push_back(s);
}

std::vector<RecordingSet> Recording::firstSets(size_t n, size_t* with_frames) const {
  std::vector<RecordingSet> out(sets_.begin(), n > 0 && n < sets_.size()
                                                   ? sets_.begin() + static_cast<long>(n)
                                                   : sets_.end());
  if (with_frames)
    *with_frames = static_cast<size_t>(
        std::count_if(out.begin(), out.end(), [](const RecordingSet& s) { return s.has_frames; }));
  return out;
}

std::vector<RecordingSet> Recording::setsWithoutFrames() const {
  std::vector<RecordingSet> out;
  for (const auto& s : sets_)
    if (!s.has_frames) out.push_back(s);
  return out;
}

size_t Recording::setsWithFrames() const {
  size_t n = 0;
  for (const auto& s : sets_)
    n += s.has_frames;
  return n;
}

cv::Mat Recording::image(const RecordingSet& set, size_t camera) const {
  if (camera >= cameras_.size() || !set.has_frames) return {};
  if (kind_ == RecordingKind::kClip) {
    // A clip holds every camera's frame of every pose: one missing, unreadable or not the size
    // rig.yaml gives is a damaged clip, said, never an image quietly left out.
    const fs::path f = folder_ / "frames" / poseDirName(set.seq) / (cameras_[camera] + ".png");
    if (!fs::exists(f)) throw StoreError(f.string() + ": missing");
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_UNCHANGED);
    if (img.empty()) throw StoreError(f.string() + ": not a readable PNG (truncated?)");
    const cv::Size want = clip_sizes_[camera];
    if (img.size() != want)
      throw StoreError(f.string() + ": " + std::to_string(img.cols) + "x" +
                       std::to_string(img.rows) + " where rig.yaml gives " + cameras_[camera] +
                       " " + std::to_string(want.width) + "x" + std::to_string(want.height));
    if (img.depth() != CV_8U)
      throw StoreError(f.string() + ": not 8-bit (the cameras record 8-bit frames)");
    return img;
  }
  if (!reader_)
    return cv::imread(
        (folder_ / "frames" / setDirName(set.seq) / (cameras_[camera] + ".png")).string(),
        cv::IMREAD_UNCHANGED);
  const auto it = store_line_.find(set.seq);
  if (it == store_line_.end()) return {};
  StoredFrame f;
  if (!reader_->read(reader_->sets()[it->second], camera, &f)) return {};
  return toMat(f);
}

std::vector<cv::Mat> Recording::images(const RecordingSet& set,
                                       std::vector<std::string>* problems) const {
  std::vector<cv::Mat> out(cameras_.size());
  std::vector<std::string> errors(cameras_.size());
  tbb::parallel_for(size_t{0}, cameras_.size(), [&](size_t c) {
    try {
      out[c] = image(set, c);
    } catch (const StoreError& e) {
      errors[c] = e.what();
    }
  });
  for (const auto& e : errors) {
    if (e.empty()) continue;
    if (!problems) throw StoreError(e);
    problems->push_back(e);
  }
  return out;
}

std::vector<std::string> incompleteness(const Recording& rec, const std::vector<RecordingSet>& sets,
                                        size_t unreadable) {
  std::vector<std::string> out;
  std::map<std::string, size_t> without;
  size_t none = 0, partial = 0;
  for (const auto& s : sets) {
    if (!s.has_frames) {
      ++none;
      ++without[s.cause.empty() ? "unknown" : s.cause];
    } else if (s.outcome == "partial" || static_cast<size_t>(s.cameras) < rec.cameras().size()) {
      ++partial;
    }
  }
  if (none > 0) {
    std::string causes;
    for (const auto& [cause, n] : without)
      causes += (causes.empty() ? "" : ", ") + std::to_string(n) + " " + cause;
    out.push_back(std::to_string(none) + " of " + std::to_string(sets.size()) +
                  " sets without frames (" + causes + ")");
  }
  if (partial > 0)
    out.push_back(std::to_string(partial) + " of " + std::to_string(sets.size()) +
                  " sets partial (a camera's frame missing)");
  if (unreadable > 0)
    out.push_back(std::to_string(unreadable) +
                  " camera frames could not be read (bad records or files; listed above)");
  for (const auto& c : rec.contradictions())
    out.push_back(c);
  return out;
}

}  // namespace handscan::store
