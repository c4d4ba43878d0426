// What a calibration writes: rig.yaml with a `calibration` record (date, input, board and the
// figures per camera) that loadRig ignores, and calibration.json with the same figures, the
// warnings and each camera's corner coverage map for the report.
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "processing/calibration/projector_solver.h"
#include "processing/calibration/rig_solver.h"

namespace handscan::calib {

struct CalibrationMeta {
  std::string input;           // the clip or session calibrated from
  std::string projector_note;  // where the projector's calibration came from
  std::string date;            // ISO 8601 UTC; now when empty
  double max_rms_px = 0;       // the flagging threshold the calibration used
};

nlohmann::json calibrationJson(const CalibrationResult& result,
                               const CalibrationObservations& observations,
                               const CalibrationMeta& meta);

// The projector's calibration for the record's `projector_calibration`: its figures, each
// projector-lit frame set's, what was held at `nominal_source`'s values, and the model.
nlohmann::json projectorJson(const ProjectorCapture& capture, const ProjectorCalibration& result,
                             const std::string& nominal_source);

// The record's one-line account of a calibrated projector: sets, centres, edge points and their
// RMS, and what was held at `nominal_source`'s values.
std::string projectorNote(const ProjectorCalibration& result, const std::string& nominal_source);

// Writes `rig_yaml` (through a temporary file renamed into place) with `projector` and the
// record, then the record beside it as `<stem>_calibration.json`, whose path it returns. The
// cameras are those `result.rig` calibrated.
std::filesystem::path writeCalibratedRig(const CalibrationResult& result,
                                         const PinholeModel& projector,
                                         const nlohmann::json& record,
                                         const std::filesystem::path& rig_yaml);

std::string utcNow();

// The predicted standard deviations a calibrated rig.yaml's record holds per camera (the
// largest of the centre's, mm, and of the orientation's, degrees); empty for a rig.yaml without
// the record (the simulator's truth, a hand-made rig), without the cameras that have none (a
// calibration run with --no-uncertainty). Throws std::runtime_error naming an unreadable file.
struct CameraSigma {
  double center_mm = 0;
  double rotation_deg = 0;
};
std::map<std::string, CameraSigma> readCameraSigmas(const std::filesystem::path& rig_yaml);

// A 3-D Gaussian error exceeds 3 times the largest of its axes' σ with at most this
// probability: P(χ²₃ > 9).
inline constexpr double kBeyond3SigmaShare = 0.0293;

}  // namespace handscan::calib
