// The processing stages a session can run, by name: the one list that the configuration
// (pipeline.stages), StartSession's stages, `handscan bench capture --stages` and the docs
// (docs/service.md) take their names from, with what each stage needs and how it is made.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "daemon/processing_graph.h"

namespace handscan {

struct StageKind {
  const char* name;
  const char* summary;  // one line, for errors and --help
  bool needs_calibration;
  bool needs_hand_model;
  // Makes the stage from the rig's calibration and the hand model (each empty when the stage
  // does not need it). Throws, naming the file, when one cannot be read.
  std::unique_ptr<FrameSetStage> (*make)(const std::filesystem::path& calibration,
                                         const std::filesystem::path& hand_model);
};

// frame-stats, markers, oneshot, in that order.
const std::vector<StageKind>& stageKinds();
// The stage called `name`, or null.
const StageKind* findStage(std::string_view name);
// "frame-stats, markers, oneshot": for messages.
std::string stageNameList();

// Makes the stage called `name` with the calibration and hand model it needs. Throws
// std::runtime_error saying what is missing ("no calibration (set calibration: or sim.clip:)")
// or unreadable, std::invalid_argument for a name that is not a stage.
std::unique_ptr<FrameSetStage> makeStage(std::string_view name,
                                         const std::filesystem::path& calibration,
                                         const std::filesystem::path& hand_model);

}  // namespace handscan
