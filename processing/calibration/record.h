// What a calibration writes: rig.yaml with a `calibration` record (date, input, board and the
// figures per camera) that loadRig ignores, and calibration.json with the same figures, the
// warnings and each camera's corner coverage map for the report.
#pragma once

#include <filesystem>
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

}  // namespace handscan::calib
