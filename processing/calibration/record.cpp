#include "processing/calibration/record.h"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <opencv2/core.hpp>

namespace handscan::calib {
namespace fs = std::filesystem;
using nlohmann::json;

std::string utcNow() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

json calibrationJson(const CalibrationResult& r, const CalibrationObservations& obs,
                     const CalibrationMeta& meta) {
  json cams = json::array();
  for (size_t c = 0; c < r.cameras.size(); ++c) {
    const auto& q = r.cameras[c];
    json map = json::array();
    for (int y = 0; y < q.coverage_map.rows; ++y) {
      json row = json::array();
      for (int x = 0; x < q.coverage_map.cols; ++x)
        row.push_back(q.coverage_map.at<int>(y, x));
      map.push_back(row);
    }
    json cam = {{"name", q.name},
                {"role", toString(obs.cameras[c].role)},
                {"width", obs.cameras[c].width},
                {"height", obs.cameras[c].height},
                {"calibrated", q.calibrated},
                {"problem", q.problem},
                {"views", q.views},
                {"steep_views", q.steep_views},
                {"corners", q.corners},
                {"dropped", q.dropped},
                {"rms_px", q.rms_px},
                {"coverage", q.coverage},
                {"sigma_center_mm", q.sigma_center_mm},
                {"sigma_rotation_deg", q.sigma_rotation_deg},
                {"coverage_map", map}};
    const int i = r.rig.cameraIndex(q.name);
    if (i >= 0) {
      const auto& k = r.rig.cameras[static_cast<size_t>(i)];
      const Eigen::Vector3d C = k.center();
      cam["center_mm"] = {C.x(), C.y(), C.z()};
      cam["axis"] = {k.R(2, 0), k.R(2, 1), k.R(2, 2)};  // viewing direction, world
      cam["fx"] = k.K(0, 0);
      cam["fy"] = k.K(1, 1);
      cam["cx"] = k.K(0, 2);
      cam["cy"] = k.K(1, 2);
      cam["dist"] = {k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]};
    }
    cams.push_back(cam);
  }
  int calibrated = 0;
  for (const auto& q : r.cameras)
    calibrated += q.calibrated;
  return {{"format", "handscan-calibration/1"},
          {"date", meta.date.empty() ? utcNow() : meta.date},
          {"tool", "handscan calibrate"},
          {"input", meta.input},
          {"board", obs.board.toString()},
          {"table_frame_set", obs.table_frame_set},
          {"table_origin_mm",
           {obs.table_origin_mm.x(), obs.table_origin_mm.y(), obs.table_origin_mm.z()}},
          {"frame_sets", obs.detections.size()},
          {"frame_sets_used", r.frame_sets_used.size()},
          {"observations", r.observations},
          {"dropped", r.dropped},
          {"iterations", r.iterations},
          {"rms_px", r.rms_px},
          {"max_rms_px", meta.max_rms_px},
          {"cameras_calibrated", calibrated},
          {"cameras_total", r.cameras.size()},
          {"complete", r.complete()},
          {"projector", meta.projector_note},
          {"warnings", r.warnings},
          {"cameras", cams}};
}

json projectorJson(const ProjectorCapture& capture, const ProjectorCalibration& r,
                   const std::string& nominal_source) {
  json sets = json::array();
  for (const auto& s : capture.sets) {
    json j = {{"frame_set", s.frame_set},  {"board_set", s.board_set},     {"views", s.views},
              {"decoded", s.observations}, {"edge_points", s.edge_points}, {"problem", s.problem}};
    for (const auto& f : r.sets)
      if (f.frame_set == s.frame_set) {
        j["observations"] = f.observations;
        j["rms_px"] = f.rms_px;
        j["used"] = f.used;
      }
    sets.push_back(j);
  }
  const auto& p = r.projector;
  const Eigen::Vector3d C = p.center();
  return {{"lit_frame_sets", capture.sets.size()},
          {"frame_sets_used", r.setsUsed()},
          {"observations", r.observations},
          {"dropped", r.dropped},
          {"rms_px", r.rms_px},
          {"rows", r.rows},
          {"fy_fitted", r.fy_fitted},
          {"edge_points", r.edge_points},
          {"edge_sets", r.edge_sets},
          {"edge_dropped", r.edge_dropped},
          {"edge_rms_rows", r.edge_rms_rows},
          {"sigma_center_mm", r.sigma_center_mm},
          {"sigma_rotation_deg", r.sigma_rotation_deg},
          {"held", r.held},
          {"nominal", nominal_source},
          {"center_mm", {C.x(), C.y(), C.z()}},
          {"axis", {p.R(2, 0), p.R(2, 1), p.R(2, 2)}},
          {"stripes", {p.R(1, 0), p.R(1, 1), p.R(1, 2)}},
          {"fx", p.K(0, 0)},
          {"cx", p.K(0, 2)},
          {"fy", p.K(1, 1)},
          {"cy", p.K(1, 2)},
          {"dist", {p.dist[0], p.dist[1], p.dist[2], p.dist[3], p.dist[4]}},
          {"warnings", r.warnings},
          {"sets", sets}};
}

std::string projectorNote(const ProjectorCalibration& r, const std::string& nominal_source) {
  const int used = r.setsUsed();
  char buf[240];
  if (r.rows)
    std::snprintf(buf, sizeof buf,
                  "calibrated from %d projector-lit frame sets: %d stripe centres (RMS %.3f px), "
                  "%d points of the pattern's edges (RMS %.3f rows); ",
                  used, r.observations, r.rms_px, r.edge_points, r.edge_rms_rows);
  else
    std::snprintf(buf, sizeof buf,
                  "calibrated from %d projector-lit frame sets: %d stripe centres (RMS %.3f px); ",
                  used, r.observations, r.rms_px);
  std::string note = buf;
  note.append("held at ").append(nominal_source).append("'s: ").append(r.held);
  return note;
}

fs::path writeCalibratedRig(const CalibrationResult& r, const PinholeModel& projector,
                            const json& record, const fs::path& rig_yaml) {
  RigCalibration rig = r.rig;
  rig.projector = projector;
  const fs::path tmp = rig_yaml.string() + ".partial.yaml";
  saveRig(rig, tmp, [&](cv::FileStorage& f) {
    f << "calibration"
      << "{";
    f << "date" << record.at("date").get<std::string>();
    f << "tool" << record.at("tool").get<std::string>();
    f << "input" << record.at("input").get<std::string>();
    f << "board" << record.at("board").get<std::string>();
    f << "frame_sets_used" << static_cast<int>(r.frame_sets_used.size());
    f << "observations" << r.observations;
    f << "rms_px" << r.rms_px;
    f << "projector" << record.at("projector").get<std::string>();
    if (record.contains("projector_calibration") && record["projector_calibration"].is_object()) {
      const json& pc = record["projector_calibration"];
      f << "projector_frame_sets_used" << pc.at("frame_sets_used").get<int>();
      f << "projector_observations" << pc.at("observations").get<int>();
      f << "projector_rms_px" << pc.at("rms_px").get<double>();
      f << "projector_held" << pc.at("held").get<std::string>();
    }
    f << "cameras"
      << "[";
    for (const auto& q : r.cameras) {
      if (!q.calibrated) continue;
      f << "{"
        << "name" << q.name << "views" << q.views << "corners" << q.corners << "rms_px" << q.rms_px
        << "coverage" << q.coverage << "sigma_center_mm" << q.sigma_center_mm
        << "sigma_rotation_deg" << q.sigma_rotation_deg << "}";
    }
    f << "]"
      << "}";
  });
  try {
    loadRig(tmp);  // what the rest of the system will read must read back
  } catch (...) {
    fs::remove(tmp);
    throw;
  }
  fs::rename(tmp, rig_yaml);
  const fs::path json_path =
      rig_yaml.parent_path() / (rig_yaml.stem().string() + "_calibration.json");
  std::ofstream f(json_path);
  f << record.dump(1) << "\n";
  if (!f) throw std::runtime_error(json_path.string() + ": cannot write");
  return json_path;
}

std::map<std::string, CameraSigma> readCameraSigmas(const fs::path& rig_yaml) {
  std::map<std::string, CameraSigma> out;
  try {
    cv::FileStorage f(rig_yaml.string(), cv::FileStorage::READ);
    if (!f.isOpened()) throw std::runtime_error(rig_yaml.string() + ": cannot read");
    const cv::FileNode record = f["calibration"];
    if (!record.isMap()) return out;
    const cv::FileNode cams = record["cameras"];
    if (!cams.isSeq()) return out;
    for (const auto& c : cams) {
      if (!c.isMap() || !c["name"].isString()) continue;  // not a camera's entry
      const std::string name = c["name"];
      CameraSigma s;
      s.center_mm = c["sigma_center_mm"].isReal() ? static_cast<double>(c["sigma_center_mm"]) : -1;
      s.rotation_deg =
          c["sigma_rotation_deg"].isReal() ? static_cast<double>(c["sigma_rotation_deg"]) : -1;
      if (!name.empty() && s.center_mm > 0 && s.rotation_deg > 0) out[name] = s;
    }
  } catch (const cv::Exception& e) {
    throw std::runtime_error(rig_yaml.string() + ": cannot read its calibration record: " + e.msg);
  }
  return out;
}

}  // namespace handscan::calib
