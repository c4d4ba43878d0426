// Matches frames to triggers and assembles one FrameSet per trigger.
//
// Driver threads hand frames over through per-camera single-producer rings (moodycamel
// ReaderWriterQueue, try_enqueue only: a full ring drops the frame and counts it); the trigger
// thread hands over trigger records the same way. One assembler thread matches each frame to
// its trigger by the camera's own timestamp: the interval since the camera's previous frame,
// laid on the trigger log (so drops, wrapping frame ids and irregular rates do not matter).
// The session's first frame belongs to the pulse one expected latency before it (the first pulse,
// unless that frame was lost); the other cameras' first frames are anchored by that frame's
// latency, a camera's first frame after a reconnection by its own. A
// first frame waits (up to 150 ms) for the camera's second: the smaller host-minus-camera clock
// offset of the two undoes a late first delivery (a GigE stream holds frames back behind an
// incomplete one). Frames from before the first pulse are discarded. Sets leave strictly in trigger
// order, as soon as every camera is accounted for (its frame arrived, it was lost at the trigger,
// or it has already delivered a later frame), else when their deadline passes: partial sets carry a
// missing mask.
#pragma once

#include <concurrentqueue/concurrentqueue.h>
#include <concurrentqueue/lightweightsemaphore.h>
#include <readerwriterqueue/readerwriterqueue.h>

#include <atomic>
#include <deque>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "daemon/trigger_scheduler.h"
#include "drivers/camera/camera_device.h"

namespace handscan {

struct AssemblerOptions {
  int cameras = 0;
  int64_t set_timeout_ns = 250'000'000;  // after the trigger
  size_t ring_capacity = 64;             // frames per camera
  // Per camera: expected trigger → frame-complete latency, used to anchor first frames.
  std::vector<int64_t> expected_latency_ns;
};

struct AssemblerCounters {
  std::atomic<uint64_t> sets_complete{0};
  std::atomic<uint64_t> sets_partial{0};
  std::atomic<uint64_t> frames_matched{0};
  std::atomic<uint64_t> frames_late{0};    // their set had already left
  std::atomic<uint64_t> frames_orphan{0};  // no trigger fits
  std::atomic<uint64_t> frames_before_start{0};
  std::atomic<uint64_t> frames_duplicate{0};
  std::atomic<uint64_t> busy_ns{0};  // assembler thread CPU time
};

// \context onFrame: driver threads, one producer per camera; onTrigger: one trigger thread at a
// time; onStateChange: driver threads; start/stop and the counters: a control thread. `emit` runs
// on the assembler thread.
class FrameSetAssembler : public FrameSink, public TriggerListener {
 public:
  using Emit = std::function<void(FrameSet&&)>;
  FrameSetAssembler(AssemblerOptions options, Emit emit, CameraCounters* const* camera_counters);
  ~FrameSetAssembler() override;

  void start();
  // Emits what is pending (partial sets for what never arrived) and stops the thread.
  void stop();

  // Matches what has arrived and emits what is ready. The assembler thread calls it; a
  // benchmark or test may call it instead of start(), from one thread.
  void poll() { drain(false); }

  void onFrame(FrameRef&& frame) override;
  void onStateChange(int camera, CameraState state) override;
  void onTrigger(const TriggerRecord& record) override;

  const AssemblerCounters& counters() const { return counters_; }
  // Frames each camera delivered that were matched to a trigger.
  uint64_t framesMatched(int camera) const { return matched_[camera].load(); }
  CameraState cameraState(int camera) const { return states_[camera].load(); }

 private:
  struct CameraTrack {
    bool anchored = false;
    uint64_t last_seq = 0;
    int64_t last_camera_ns = 0;  // camera clock of the previous matched frame
    int64_t latency_ns = 0;      // learnt, or the expected one
    bool holding = false;        // `held` is a first frame waiting for the camera's next one
    FrameRef held;
  };
  struct Pending {
    TriggerRecord trigger;
    FrameSet set;
    std::vector<bool> awaited;  // cameras not lost when the trigger went out
  };

  void run();
  void drain(bool final);
  void place(FrameRef&& f);
  // Places a held first frame by the smaller of its own and `other_offset_ns` host-minus-camera
  // clock offsets.
  void placeHeld(CameraTrack& t, int64_t other_offset_ns);
  // Finds the frame's trigger; `complete_ns` is when the frame was complete on the host clock.
  void match(FrameRef&& f, int64_t complete_ns);
  void emitReady(int64_t now, bool flush);
  Pending* pending(uint64_t seq);
  int64_t triggerTime(uint64_t seq) const;

  AssemblerOptions options_;
  Emit emit_;
  std::vector<CameraCounters*> camera_counters_;
  std::vector<std::unique_ptr<moodycamel::ReaderWriterQueue<FrameRef>>> rings_;
  moodycamel::ReaderWriterQueue<TriggerRecord> triggers_{4096};
  moodycamel::LightweightSemaphore wake_{0, 1};  // no spinning: it would burn a core
  std::unique_ptr<std::atomic<CameraState>[]> states_;
  std::unique_ptr<std::atomic<uint64_t>[]> matched_;
  AssemblerCounters counters_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  // Assembler-thread state.
  std::vector<CameraTrack> tracks_;
  std::deque<Pending> pending_;    // by seq, oldest first
  std::deque<TriggerRecord> log_;  // recent triggers, by seq
  uint64_t next_emit_ = 0;
  bool any_trigger_ = false;
  int64_t anchor_latency_ns_ = -1;  // first frame of the session, trigger → complete
};

}  // namespace handscan
