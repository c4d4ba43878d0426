// The marker stage of the daemon's processing graph: detection on every camera (parallel),
// triangulation, labelling and segment motions for each frame set. The graph works on several
// sets at once and out of order, so each set is solved on its own: no tracking from the
// previous set (the search and the labeller's rigid-body and joint searches do not need it).
#pragma once

#include <memory>
#include <string>

#include "core/calibration.h"
#include "core/hand_model.h"
#include "daemon/processing_graph.h"
#include "processing/markers/marker_pipeline.h"

namespace handscan {

class MarkerStage : public FrameSetStage {
 public:
  // The rig's calibration and the hand model; throws HandModelError without a reference pose.
  MarkerStage(RigCalibration rig, HandModel model, MarkerOptions options = {});
  std::string name() const override { return "markers"; }
  void process(const FrameSet& set, FrameSetResult& result) override;

 private:
  RigCalibration rig_;
  MarkerOptions options_;
  Triangulator triangulator_;
  Labeller prototype_;  // never labels: each set labels with a fresh copy
  std::shared_ptr<const std::vector<std::string>> names_;
};

}  // namespace handscan
