// What the processing graph makes of one frame set, as recorded and published.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/frame.h"
#include "processing/markers/labeller.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan {

// What the assembler made of a trigger: every camera's frame, or some missing.
enum class SetOutcome { kComplete, kPartial };
const char* toString(SetOutcome outcome);

// The frame-statistics stage's figures for one camera image.
struct FrameStats {
  float mean_level = 0;  // DN
  int green_dots = 0;    // bright blobs on the green sites
};

// The marker stage's output for one frame set.
struct MarkerSetResult {
  struct Point {
    int segment = -1;          // -1: unlabelled
    int marker = -1;           // index in the segment's markers
    Eigen::Vector3f position;  // world, mm
    float residual_px = 0;
    int views = 0;
  };
  std::vector<Point> points;
  std::vector<SegmentMotion> segments;  // per hand segment, `valid` says whether it was solved
  std::shared_ptr<const std::vector<std::string>> segment_names;
  float ms = 0;  // time the stage took on this set
};

// What the one-shot stage made of a set's scanner frames.
struct OneshotSetResult {
  struct View {
    int camera = -1;       // rig index
    bool decoded = false;  // false when the camera's frame was missing
    RangeImage range;      // valid when decoded (its buffers are reused from set to set)
    CameraMesh mesh;       // world coordinates
    int decoded_px = 0;
  };
  std::vector<View> views;  // one per scanner camera
  float ms = 0;             // time the stage took on this set
};

// What the daemon's subscribers get of a one-shot result (the range images stay behind).
struct OneshotSummary {
  int views = 0, decoded = 0;
  uint64_t decoded_px = 0, triangles = 0;
  float ms = 0;
};

inline OneshotSummary summarize(const OneshotSetResult& r) {
  OneshotSummary s;
  s.views = static_cast<int>(r.views.size());
  for (const auto& v : r.views) {
    if (!v.decoded) continue;
    ++s.decoded;
    s.decoded_px += static_cast<uint64_t>(v.decoded_px);
    s.triangles += v.mesh.mesh.triangles.size();
  }
  s.ms = r.ms;
  return s;
}

struct FrameSetResult {
  std::string session;  // the session's name
  uint64_t seq = 0;
  int64_t planned_ns = 0;    // when the trigger was due
  int64_t trigger_ns = 0;    // when it went out
  int64_t emitted_ns = 0;    // assembler let the set go
  int64_t processed_ns = 0;  // left the sequencer
  bool projector_lit = false;
  SetOutcome outcome = SetOutcome::kComplete;
  // Whether the live stages ran on the set (false: skipped while they were busy; the store
  // records it all the same).
  bool processed = true;
  std::vector<bool> missing;
  std::vector<FrameStatus> status;  // per camera, for present frames
  std::vector<int64_t> arrival_ns;  // per camera, CLOCK_MONOTONIC the frame was complete, 0: none
  std::vector<FrameStats> stats;    // per camera (zeros for missing or unprocessed ones)
  std::shared_ptr<const MarkerSetResult> markers;   // when the marker stage runs
  std::shared_ptr<const OneshotSetResult> oneshot;  // when the one-shot stage runs
  std::optional<OneshotSummary> oneshot_summary;    // instead of `oneshot` on the daemon's bus
  std::vector<float> stage_ms;                      // per stage in graph order, when processed
};

}  // namespace handscan
