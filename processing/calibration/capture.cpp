#include "processing/calibration/capture.h"

#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "store/manifest.h"

namespace handscan::calib {
namespace fs = std::filesystem;

CalibrationTarget loadTarget(const fs::path& yaml) {
  const std::string where = yaml.string();
  YAML::Node n;
  try {
    n = YAML::LoadFile(yaml.string());
  } catch (const YAML::Exception& e) {
    throw BoardSpecError(where + ": " + e.what());
  }
  CalibrationTarget t;
  const std::string target = n["target"] ? n["target"].as<std::string>("") : "";
  if (target != "charuco")
    throw BoardSpecError(where + ": target: expected 'charuco', got '" + target + "'");
  if (!n["board"])
    throw BoardSpecError(where + ": board: missing (a mapping of the board's fields)");
  t.board = boardFromYaml(n["board"], where + ": board");
  if (const YAML::Node table = n["table"]) {
    if (table["frame_set"]) {
      try {
        t.table_frame_set = table["frame_set"].as<int>();
      } catch (const YAML::Exception&) {
        throw BoardSpecError(where + ": table.frame_set: expected an integer, got '" +
                             table["frame_set"].as<std::string>("?") + "'");
      }
      if (t.table_frame_set < 0)
        throw BoardSpecError(where + ": table.frame_set: must be >= 0, got " +
                             std::to_string(t.table_frame_set));
    }
    if (const YAML::Node o = table["origin_mm"]) {
      if (!o.IsSequence() || o.size() != 3)
        throw BoardSpecError(where + ": table.origin_mm: expected [x, y, z] in mm");
      for (int i = 0; i < 3; ++i) {
        try {
          t.table_origin_mm[i] = o[i].as<double>();
        } catch (const YAML::Exception&) {
          throw BoardSpecError(where + ": table.origin_mm[" + std::to_string(i) +
                               "]: expected a number, got '" + o[i].as<std::string>("?") + "'");
        }
      }
    }
  }
  return t;
}

std::optional<CalibrationTarget> recordingTarget(const store::Recording& rec) {
  if (fs::exists(rec.folder() / "target.yaml")) return loadTarget(rec.folder() / "target.yaml");
  const fs::path manifest = rec.folder() / store::kManifestFile;
  if (rec.kind() != store::RecordingKind::kSession) return std::nullopt;
  const auto read = store::SessionManifest::read(rec.folder());  // ManifestError: invalid_argument
  if (!read) return std::nullopt;
  const nlohmann::json& m = read->json();
  const auto md = m.find("metadata");
  if (md == m.end() || !md->is_object() || !md->contains("board")) return std::nullopt;
  const std::string where = manifest.string() + ": metadata.";
  auto text = [&](const char* key) {
    const auto& v = (*md)[key];
    if (!v.is_string()) throw BoardSpecError(where + key + ": expected a string");
    return v.get<std::string>();
  };
  CalibrationTarget t;
  const std::string spec = text("board");
  try {
    t.board = parseBoardSpec(spec);
  } catch (const BoardSpecError& e) {
    throw BoardSpecError(where + "board: " + e.what());
  }
  if (md->contains("table_set")) {
    const std::string v = text("table_set");
    try {
      t.table_frame_set = std::stoi(v);
    } catch (const std::exception&) {
      throw BoardSpecError(where + "table_set: expected a frame set number, got '" + v + "'");
    }
  }
  if (md->contains("table_origin_mm")) {
    const std::string v = text("table_origin_mm");
    std::istringstream in(v);
    char c1 = 0, c2 = 0;
    if (!(in >> t.table_origin_mm.x() >> c1 >> t.table_origin_mm.y() >> c2 >>
          t.table_origin_mm.z()) ||
        c1 != ',' || c2 != ',')
      throw BoardSpecError(where + "table_origin_mm: expected x,y,z in mm, got '" + v + "'");
  }
  return t;
}

cv::Mat toGray(const cv::Mat& frame) {
  cv::Mat gray;
  if (frame.channels() == 3)
    cv::cvtColor(frame, gray, cv::COLOR_BGR2GRAY);
  else
    // OpenCV names Bayer layouts by the second row: RGGB (R at (0,0)) is its "BayerBG". On a
    // Mono8 frame this blends neighbours alike and changes nothing of a grey scene.
    cv::cvtColor(frame, gray, cv::COLOR_BayerBG2GRAY);
  return gray;
}

CalibrationObservations detectObservations(const store::Recording& rec,
                                           const CalibrationTarget& target,
                                           const std::function<void(int, int)>& progress,
                                           std::vector<std::string>* problems) {
  CalibrationObservations obs;
  obs.board = target.board;
  obs.table_frame_set = target.table_frame_set;
  obs.table_origin_mm = target.table_origin_mm;
  std::optional<RigCalibration> nominal;
  if (fs::exists(rec.calibrationPath())) nominal = loadRig(rec.calibrationPath());
  for (const auto& name : rec.cameras()) {
    CameraSlot slot;
    slot.name = name;
    if (nominal) {
      const int i = nominal->cameraIndex(name);
      if (i >= 0) {
        const auto& c = nominal->cameras[static_cast<size_t>(i)];
        slot.role = c.role;
        slot.width = c.width;
        slot.height = c.height;
      }
    }
    obs.cameras.push_back(slot);
  }
  const CharucoBoard board(target.board);
  const auto& sets = rec.sets();
  if (target.table_frame_set >= static_cast<int>(sets.size()))
    throw std::invalid_argument("table frame set: " + std::to_string(target.table_frame_set) +
                                " is not in " + rec.folder().string() + " (" +
                                std::to_string(sets.size()) + " frame sets)");
  const auto framed = std::count_if(sets.begin(), sets.end(),
                                    [](const store::RecordingSet& s) { return s.has_frames; });
  const auto lit = std::count_if(sets.begin(), sets.end(), [](const store::RecordingSet& s) {
    return s.has_frames && s.projector_lit;
  });
  if (framed > 0 && lit == framed)
    throw std::invalid_argument(
        rec.folder().string() +
        ": every frame set was lit by the projector, whose stripes hide the board from the "
        "cameras: record the calibration with --projector off (or every:2 for the projector's "
        "part)");
  const size_t nc = obs.cameras.size();
  for (size_t k = 0; k < sets.size(); ++k) {
    std::vector<BoardDetection> row(nc);
    // Sets lit by the projector are for its calibration: the stripes disturb the board's.
    if (sets[k].has_frames && !sets[k].projector_lit) {
      const std::vector<cv::Mat> images = rec.images(sets[k], problems);
      tbb::parallel_for(size_t{0}, nc, [&](size_t c) {
        if (images[c].empty()) return;
        row[c] = board.detect(toGray(images[c]));
      });
      for (size_t c = 0; c < nc; ++c) {
        if (images[c].empty()) continue;
        auto& slot = obs.cameras[c];
        if (slot.width == 0) {
          slot.width = images[c].cols;
          slot.height = images[c].rows;
        } else if (slot.width != images[c].cols || slot.height != images[c].rows) {
          throw std::invalid_argument(
              rec.folder().string() + ": " + slot.name + ": frame set " + std::to_string(k) +
              " is " + std::to_string(images[c].cols) + "x" + std::to_string(images[c].rows) +
              ", the rig says " + std::to_string(slot.width) + "x" + std::to_string(slot.height));
        }
      }
    } else if (problems && !sets[k].has_frames) {
      problems->push_back("frame set " + std::to_string(sets[k].seq) + ": no frames (" +
                          sets[k].cause + ")");
    }
    obs.detections.push_back(std::move(row));
    if (progress) progress(static_cast<int>(k + 1), static_cast<int>(sets.size()));
  }
  return obs;
}

}  // namespace handscan::calib
