// In-process simulated cameras. A SimCameraHost owns one delivery thread for all of its
// cameras: on each trigger edge every streaming camera "exposes", and its frame arrives after
// exposure + readout + the transfer time of its link, zero-copy from a SimFrameSource.
// Faults (drops, corrupt frames, stalls, disconnects) are injected deterministically.
#pragma once

#include <readerwriterqueue/readerwriterqueue.h>

#include <atomic>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "drivers/camera/camera_device.h"
#include "drivers/camera/sim/sim_frame_source.h"
#include "drivers/trigger/trigger_line.h"

namespace handscan {

enum class SimLink { kGigE, k10GigE, kNone };
const char* toString(SimLink link);
bool parseSimLink(const std::string& name, SimLink* link);
double linkBitsPerSecond(SimLink link);  // 0 for kNone

struct SimFaults {
  double drop_probability = 0;     // frame lost on the wire (its frame id is used up)
  double corrupt_probability = 0;  // frame arrives with status corrupt
  uint64_t seed = 1;
  // The camera is gone (Lost) for triggers [lost_from, lost_until) of the session.
  int64_t lost_from = -1, lost_until = -1;
  // Frames of triggers [stall_from, stall_until) arrive `stall_ms` late.
  int64_t stall_from = -1, stall_until = -1;
  double stall_ms = 0;
  // For triggers [silent_from, silent_until) the camera streams and answers control but sends
  // nothing: a hung sensor or firmware, no error anywhere.
  int64_t silent_from = -1, silent_until = -1;
};

struct SimCameraCounters {
  std::atomic<uint64_t> injected_drops{0};
  std::atomic<uint64_t> injected_corrupt{0};
  std::atomic<uint64_t> triggers_missed_while_lost{0};
};

class SimCameraHost;

class SimCamera : public CameraDevice {
 public:
  SimCamera(SimCameraHost* host, int source_camera, std::string serial, SimFaults faults);

  void open() override;
  void configure(const CameraConfig& config) override;
  void start(FrameSink* sink, int index) override;
  void stop() override;
  void close() override;

  CameraState state() const override { return state_.load(); }
  const CameraCounters& counters() const override { return counters_; }
  std::string serial() const override { return serial_; }
  const CameraConfig& config() const override { return config_; }
  const SimCameraCounters& injected() const { return injected_; }
  // Trigger seqs whose frame was dropped on purpose. Read only after the session stopped.
  const std::vector<uint64_t>& droppedSeqs() const { return dropped_seqs_; }
  SimFaults& faults() { return faults_; }

 private:
  friend class SimCameraHost;
  void expose(const TriggerPulse& p, int64_t* arrival_ns, bool* deliver);  // host thread
  void deliver(const TriggerPulse& p);  // host thread, when the frame is due

  SimCameraHost* host_;
  int source_camera_;
  std::string serial_;
  SimFaults faults_;
  CameraConfig config_;
  std::atomic<CameraState> state_{CameraState::kClosed};
  CameraCounters counters_;
  SimCameraCounters injected_;
  std::unique_ptr<BufferPool> pool_;
  FrameSink* sink_ = nullptr;
  int index_ = -1;
  // Host-thread state.
  std::mt19937_64 rng_;
  uint64_t next_frame_id_ = 65400;  // GigE Vision 1.x block ids wrap at 16 bits; start near it
  uint64_t triggers_seen_ = 0;
  int64_t link_free_ns_ = 0;
  int64_t clock_offset_ns_ = 0;  // camera clock = host clock + offset
  bool reconnected_ = false;
  std::vector<uint64_t> dropped_seqs_;
};

// \context pulse() from the trigger thread (single producer); cameras register before the
// session starts. The host thread delivers frames to each camera's sink.
class SimCameraHost {
 public:
  SimCameraHost(std::shared_ptr<const SimFrameSource> source, SimLink link,
                double readout_us = 1000);
  ~SimCameraHost();

  void add(SimCamera* camera);
  void pulse(const TriggerPulse& p);
  // Returns once the host thread is not delivering a frame: after a camera left the
  // Streaming state, none of its frames reach its sink any more.
  void quiesce() { std::lock_guard<std::mutex> lock(delivering_); }
  const SimFrameSource& source() const { return *source_; }
  SimLink link() const { return link_; }
  double readoutUs() const { return readout_us_; }

 private:
  void run();

  std::shared_ptr<const SimFrameSource> source_;
  SimLink link_;
  double readout_us_;
  std::vector<SimCamera*> cameras_;
  moodycamel::BlockingReaderWriterQueue<TriggerPulse> pulses_{4096};
  std::atomic<bool> quit_{false};
  std::mutex delivering_;  // held by the host thread while it hands frames to sinks
  std::thread thread_;
};

// The in-process trigger wire: pulses go straight to a SimCameraHost. Pulses of seqs
// [cut_from, cut_until) are lost on it, as on a cut cable: the daemon sent them, no camera sees
// them.
class SimTriggerLine : public TriggerLine {
 public:
  explicit SimTriggerLine(SimCameraHost* host, int64_t cut_from = -1, int64_t cut_until = -1)
      : host_(host), cut_from_(cut_from), cut_until_(cut_until) {}
  void pulse(const TriggerPulse& p) override {
    const auto seq = static_cast<int64_t>(p.seq);
    if (seq >= cut_from_ && seq < cut_until_) return;
    host_->pulse(p);
  }
  std::string describe() const override { return "sim (in-process)"; }

 private:
  SimCameraHost* host_;
  int64_t cut_from_, cut_until_;
};

}  // namespace handscan
