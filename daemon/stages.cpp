#include "daemon/stages.h"

#include <stdexcept>

#include "core/calibration.h"
#include "core/hand_model.h"
#include "daemon/marker_stage.h"
#include "daemon/oneshot_stage.h"

namespace handscan {

namespace fs = std::filesystem;

const std::vector<StageKind>& stageKinds() {
  static const std::vector<StageKind> kinds = {
      {"frame-stats", "mean level and bright dots per image", false, false,
       [](const fs::path&, const fs::path&) -> std::unique_ptr<FrameSetStage> {
         return std::make_unique<FrameStatsStage>();
       }},
      {"markers", "markers triangulated, labelled, segment motions", true, true,
       [](const fs::path& rig, const fs::path& hand) -> std::unique_ptr<FrameSetStage> {
         RigCalibration calibration = loadRig(rig);  // first: its error names the file
         HandModel model = HandModel::load(hand);
         return std::make_unique<MarkerStage>(std::move(calibration), std::move(model));
       }},
      {"oneshot", "one-shot range images and meshes of the scanner views", true, false,
       [](const fs::path& rig, const fs::path&) -> std::unique_ptr<FrameSetStage> {
         return std::make_unique<OneshotStage>(loadRig(rig));
       }},
  };
  return kinds;
}

const StageKind* findStage(std::string_view name) {
  for (const StageKind& k : stageKinds())
    if (name == k.name) return &k;
  return nullptr;
}

std::string stageNameList() {
  std::string s;
  for (const StageKind& k : stageKinds())
    s += (s.empty() ? "" : ", ") + std::string(k.name);
  return s;
}

std::unique_ptr<FrameSetStage> makeStage(std::string_view name, const fs::path& calibration,
                                         const fs::path& hand_model) {
  const StageKind* k = findStage(name);
  if (!k)
    throw std::invalid_argument("unknown stage '" + std::string(name) +
                                "' (known: " + stageNameList() + ")");
  if (k->needs_calibration && calibration.empty())
    throw std::runtime_error("no calibration (set calibration: or sim.clip:)");
  if (k->needs_hand_model && hand_model.empty())
    throw std::runtime_error("no hand model (set hand_model: or sim.clip:)");
  return k->make(k->needs_calibration ? calibration : fs::path(),
                 k->needs_hand_model ? hand_model : fs::path());
}

}  // namespace handscan
