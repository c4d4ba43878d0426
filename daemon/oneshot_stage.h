// The one-shot stage of the daemon's processing graph: each scanner camera's frame decoded into
// a range image (the scanner cameras in parallel), the views' labels checked against each other
// (crossCheck), and each view meshed in world coordinates.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "core/mutex.h"
#include "daemon/processing_graph.h"
#include "processing/oneshot/decode.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan {

class OneshotStage : public FrameSetStage {
 public:
  // Throws std::runtime_error when the rig has no scanner camera.
  explicit OneshotStage(RigCalibration rig, RangeMeshOptions mesh = {});
  std::string name() const override { return "oneshot"; }
  void process(const FrameSet& set, FrameSetResult& result) override;

 private:
  RigCalibration rig_;
  RangeMeshOptions mesh_;
  StripePattern pattern_;
  std::vector<size_t> scanners_;  // rig indices
  std::vector<std::unique_ptr<StripeDecoder>> decoders_;
  // Results no one holds any more are decoded into again: a set's range images are ~130 MB,
  // and fresh memory of that size costs more in page faults than decoding does.
  Mutex pool_mutex_;
  std::vector<std::shared_ptr<OneshotSetResult>> pool_ ABSL_GUARDED_BY(pool_mutex_);
  std::shared_ptr<OneshotSetResult> reuse();
};

}  // namespace handscan
