// The camera interface the capture pipeline sees. Backends: aravis/ (GigE Vision), sim/.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "core/frame.h"

namespace handscan {

enum class CameraState { kClosed, kOpen, kStreaming, kLost };
const char* toString(CameraState state);

enum class TriggerSource { kLine, kSoftware, kFreeRun };
const char* toString(TriggerSource source);

struct CameraConfig {
  std::string name;  // rig position, the same in every output (e.g. cam_07)
  std::string id;    // serial, user id or address the backend opens
  int width = 1600;
  int height = 1200;
  int offset_x = 0;
  int offset_y = 0;
  PixelFormat pixel_format = PixelFormat::kBayerRG8;
  double exposure_us = 4000;
  double gain_db = 0;
  double white_balance_red = 1, white_balance_blue = 1;  // ratios to green; 1: none
  TriggerSource trigger = TriggerSource::kLine;
  std::string trigger_line = "Line0";
  int buffers = 32;  // enough for the frame sets awaiting a deadline plus those in flight
  // GigE Vision stream options (Aravis).
  bool packet_socket = true;  // off on loopback, where it receives nothing
  bool packet_resend = true;
  int packet_size = 0;   // 0: negotiate
  int packet_delay = 0;  // ns between packets, 0: none
};

// Per-camera counters, as Aravis's stream statistics plus the pipeline's own. Every frame the
// camera began and that did not reach the pipeline is counted under exactly one cause:
// incomplete, timeouts, underruns, dropped or malformed.
// \context Written by the driver thread, read from anywhere.
struct CameraCounters {
  std::atomic<uint64_t> completed{0};
  // Closed with packets missing: resends off, or the resend budget used up.
  std::atomic<uint64_t> incomplete{0};
  // Its missing packets were asked for again and did not come within the frame's time.
  std::atomic<uint64_t> timeouts{0};
  std::atomic<uint64_t> underruns{0};  // no free buffer: the frame was dropped
  std::atomic<uint64_t> late{0};       // arrived after its frame set was emitted
  std::atomic<uint64_t> dropped{0};    // queue to the assembler full, or aborted
  std::atomic<uint64_t> reconnects{0};
  // Frames whose buffer is not width × height × pixel format: refused by the assembler (a
  // frame of the wrong size would be recorded unreadable), their sets left without them.
  std::atomic<uint64_t> malformed{0};
  // The link, in stream packets (GigE Vision): received, missing from the frames that closed
  // (what they needed less what came), asked for again, and resent in answer.
  std::atomic<uint64_t> packets_received{0};
  std::atomic<uint64_t> packets_missing{0};
  std::atomic<uint64_t> resend_requests{0};
  std::atomic<uint64_t> packets_resent{0};
};

// A camera's counters as plain numbers: since the session started when they come from
// Session::cameraCounters.
struct CameraCounts {
  uint64_t completed = 0, incomplete = 0, timeouts = 0, underruns = 0, late = 0, dropped = 0,
           reconnects = 0, malformed = 0, packets_received = 0, packets_missing = 0,
           resend_requests = 0, packets_resent = 0;
  // Frames the camera began that never reached the pipeline, each under its one cause.
  uint64_t framesLost() const { return incomplete + timeouts + underruns + dropped + malformed; }
};

// Each counter by the name the manifest, Status and the metrics give it, in that order.
struct CameraCounterField {
  const char* name;
  std::atomic<uint64_t> CameraCounters::*live;
  uint64_t CameraCounts::*count;
};
inline constexpr CameraCounterField kCameraCounterFields[] = {
    {"completed", &CameraCounters::completed, &CameraCounts::completed},
    {"incomplete", &CameraCounters::incomplete, &CameraCounts::incomplete},
    {"timeouts", &CameraCounters::timeouts, &CameraCounts::timeouts},
    {"underruns", &CameraCounters::underruns, &CameraCounts::underruns},
    {"late", &CameraCounters::late, &CameraCounts::late},
    {"dropped", &CameraCounters::dropped, &CameraCounts::dropped},
    {"reconnects", &CameraCounters::reconnects, &CameraCounts::reconnects},
    {"malformed", &CameraCounters::malformed, &CameraCounts::malformed},
    {"packets_received", &CameraCounters::packets_received, &CameraCounts::packets_received},
    {"packets_missing", &CameraCounters::packets_missing, &CameraCounts::packets_missing},
    {"resend_requests", &CameraCounters::resend_requests, &CameraCounts::resend_requests},
    {"packets_resent", &CameraCounters::packets_resent, &CameraCounts::packets_resent},
};

inline CameraCounts read(const CameraCounters& c) {
  CameraCounts k;
  for (const auto& f : kCameraCounterFields)
    k.*f.count = (c.*f.live).load(std::memory_order_relaxed);
  return k;
}
// `now` less `before`, counter by counter (0 where a counter went back).
inline CameraCounts since(const CameraCounts& now, const CameraCounts& before) {
  CameraCounts d;
  for (const auto& f : kCameraCounterFields)
    d.*f.count = now.*f.count > before.*f.count ? now.*f.count - before.*f.count : 0;
  return d;
}

// Receives frames on the driver's thread. Must return quickly and never block.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void onFrame(FrameRef&& frame) = 0;
  virtual void onStateChange(int camera, CameraState state) = 0;
};

// One camera. State machine: Closed → Open → Streaming ⇄ Lost; stop() → Open; close() →
// Closed. Illegal transitions throw std::logic_error.
// \context open/configure/start/stop/close from one control thread; softwareTrigger() from
// the trigger thread; state() and counters() from any thread.
class CameraDevice {
 public:
  virtual ~CameraDevice() = default;
  virtual void open() = 0;
  // Throws std::invalid_argument naming the setting the camera refuses.
  virtual void configure(const CameraConfig& config) = 0;
  // Frames go to sink->onFrame with FrameRef::camera = `index`. The sink must outlive stop().
  virtual void start(FrameSink* sink, int index) = 0;
  virtual void stop() = 0;
  virtual void close() = 0;
  virtual void softwareTrigger() {}

  virtual CameraState state() const = 0;
  virtual const CameraCounters& counters() const = 0;
  virtual std::string serial() const = 0;
  virtual const CameraConfig& config() const = 0;
};

}  // namespace handscan
