// What the processing graph makes of one frame set, as recorded and published.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "processing/core/frame.h"

namespace handscan {

enum class SetOutcome { kComplete, kPartial, kDropped };
const char* toString(SetOutcome outcome);

// The frame-statistics stage's figures for one camera image.
struct FrameStats {
  float mean_level = 0;  // DN
  int green_dots = 0;    // bright blobs on the green sites
};

struct FrameSetResult {
  uint64_t seq = 0;
  int64_t planned_ns = 0;    // when the trigger was due
  int64_t trigger_ns = 0;    // when it went out
  int64_t emitted_ns = 0;    // assembler let the set go
  int64_t processed_ns = 0;  // left the sequencer
  bool projector_lit = false;
  SetOutcome outcome = SetOutcome::kComplete;
  std::vector<bool> missing;
  std::vector<FrameStatus> status;      // per camera, for present frames
  std::vector<FrameStats> stats;        // per camera (zeros for missing ones)
  std::shared_ptr<const FrameSet> set;  // the pixels, kept only when raw frames are recorded
};

}  // namespace handscan
